"""The README and docs/ stay true: the Quick start's two commands, the parameter table generated
from the schema, every command and topic, every relative link, and every path they name."""

from pathlib import Path
import re

import pytest

from viscover_ros.core import params as P

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / 'README.md'
DOCS = sorted((ROOT / 'docs').glob('*.md'))
CHANGELOG = ROOT / 'CHANGELOG.md'
MEASUREMENTS = sorted((ROOT / 'docs' / 'measurements').glob('*.md'))
USER_GUIDE = ROOT / 'docs' / 'user-guide.md'
ROS_INTERFACE = ROOT / 'docs' / 'ros-interface.md'
MAX_README_LINES = 200  # a user's first page, not a log

FENCE = re.compile(r'^```.*?^```', flags=re.S | re.M)
CODE_SPAN = re.compile(r'`[^`\n]*`')
LINK = re.compile(r'!?\[[^\]\n]*\]\(([^)\s]+)\)')
# a path of the repository a doc names: a module of the package, a test, a benchmark, a script
NAMED_PATH = re.compile(r'(?<![\w./-])((?:viscover_ros/)?(?:util|core|scene|sim|runs|ros|launch|'
                        r'experiments|bench|view|cli)/[\w/]+\.py|test/test_\w+\.py|'
                        r'benchmarks/\w+\.py|scripts/[\w.]+)')


def text(path):
    return path.read_text()


def prose(markdown):
    """Return ``markdown`` without its fenced blocks and code spans (where links are not)."""
    return CODE_SPAN.sub('', FENCE.sub('', markdown))


def slug(heading):
    """Return the anchor GitHub gives a heading: `Outputs and --force`, outputs-and---force."""
    return re.sub(r'[^\w\- ]', '', heading.strip().lower()).replace(' ', '-')


def anchors(path):
    """Return the anchors of a Markdown file's headings (duplicates numbered as GitHub does)."""
    seen, out = {}, set()
    for line in FENCE.sub('', text(path)).splitlines():
        m = re.match(r'#{1,6} (.+?)#*$', line)
        if m:
            base = slug(m.group(1))
            n = seen.get(base, 0)
            seen[base] = n + 1
            out.add(base if n == 0 else f'{base}-{n}')
    return out


def subcommands():
    """Return every ``viscover VERB`` (and ``viscover VERB SUBVERB``) of the command line."""
    from viscover_ros.cli import build_parser

    def walk(parser, prefix):
        for action in parser._actions:
            if action.__class__.__name__ == '_SubParsersAction':
                for name, sub in action.choices.items():
                    yield f'{prefix} {name}'
                    yield from walk(sub, f'{prefix} {name}')

    return list(walk(build_parser(), 'viscover'))


def test_quick_start_is_one_block_of_two_commands_and_ci_runs_the_second():
    section = text(README).split('## Quick start', 1)[1].split('\n## ', 1)[0]
    blocks = re.findall(r'```[a-z]*\n(.*?)```', section, flags=re.S)
    assert len(blocks) == 1
    commands = [ln for ln in blocks[0].splitlines() if ln.strip()]
    assert commands == ['scripts/quickstart.sh', 'scripts/test.sh']
    for cmd in commands:
        assert (ROOT / cmd).stat().st_mode & 0o111, f'{cmd} is not executable'
    ci = (ROOT / '.ci' / 'run').read_text()
    assert 'scripts/test.sh' in ci
    assert 'viscover launch' in (ROOT / 'scripts' / 'quickstart.sh').read_text()
    assert '--record' in (ROOT / 'scripts' / 'quickstart.sh').read_text()


def test_the_readme_is_a_first_page_that_points_at_every_doc():
    readme = text(README)
    assert len(readme.splitlines()) <= MAX_README_LINES
    assert len(DOCS) >= 5
    for doc in DOCS + [CHANGELOG]:
        assert doc.relative_to(ROOT).as_posix() in readme, f'the README does not link {doc.name}'
    assert MEASUREMENTS, 'docs/measurements/ holds the measurement history'


def test_parameter_table_is_the_schema():
    doc = text(ROS_INTERFACE)
    assert P.markdown_table() in doc, (
        "docs/ros-interface.md: the parameter table is not the schema's: paste the output of "
        '`viscover params` under its "## Parameters"')
    for p in P.PARAMS:
        assert f'`{p.name}`' in doc


def test_no_placeholder_is_left():
    for path in [README, CHANGELOG] + DOCS:
        body = text(path)
        lines = set(body.splitlines())
        for token in ('PARAMETER_TABLE', 'MEASURED', 'LIMITATIONS'):
            assert token not in lines, (path.name, token)
        assert 'TESTS_TIMING' not in body and 'TODO' not in body, path.name


def test_every_command_is_in_the_readme_and_the_user_guide():
    readme, guide = text(README), text(USER_GUIDE)
    for command in subcommands():
        assert command in readme, f'README.md: {command}'
        assert command in guide, f'docs/user-guide.md: {command}'


def test_every_topic_is_in_the_ros_interface():
    from viscover_ros.ros.topics import recorded_topics

    doc = text(ROS_INTERFACE)
    for topic, type_name in recorded_topics(1, decentralised=True):  # central's and more
        shown = topic.replace('/robot_0/', '/robot_<i>/')
        assert f'`{shown}`' in doc, topic
        assert type_name.replace('/msg/', '/') in doc, type_name
    assert '`/coverage/next_goal`' in doc and 'viscover_interfaces/srv/NextGoal' in doc


@pytest.mark.parametrize('path', [README, CHANGELOG] + DOCS + MEASUREMENTS,
                         ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_points_at_something_that_exists(path):
    # anchors are checked in the README and the docs; the measurement files are history,
    # kept as they were written (their anchors pointed into the README of their day)
    check_anchors = path not in MEASUREMENTS
    broken = []
    for target in LINK.findall(prose(text(path))):
        if re.match(r'[a-z][a-z0-9+.-]*:', target):  # http:, https:, mailto:
            continue
        file, _, anchor = target.partition('#')
        dest = (path.parent / file).resolve() if file else path
        if not dest.exists():
            broken.append(target)
        elif anchor and check_anchors and dest.suffix == '.md' and anchor not in anchors(dest):
            broken.append(target)
    assert broken == [], f'{path.relative_to(ROOT)}: broken links {broken}'


def test_every_path_the_docs_name_exists():
    missing = []
    for path in [README] + DOCS:
        for name in set(NAMED_PATH.findall(text(path))):
            candidates = [ROOT / name, ROOT / 'viscover_ros' / name]
            if not any(c.exists() for c in candidates):
                missing.append(f'{path.name}: {name}')
    assert missing == [], missing
