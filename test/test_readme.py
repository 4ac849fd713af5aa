"""The README stays true: its set-up commands, its parameter table, its commands and topics."""

from pathlib import Path
import re

from viscover_ros.core import params as P

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / 'README.md').read_text()


def test_quick_start_is_one_block_of_two_commands_and_ci_runs_the_second():
    section = README.split('## Quick start', 1)[1].split('\n## ', 1)[0]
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


def test_parameter_table_is_the_schema():
    assert P.markdown_table() in README
    for p in P.PARAMS:
        assert f'`{p.name}`' in README


def test_no_placeholder_is_left():
    lines = set(README.splitlines())
    for token in ('PARAMETER_TABLE', 'MEASURED', 'LIMITATIONS'):
        assert token not in lines, token
    assert 'TESTS_TIMING' not in README and 'TODO' not in README


def test_every_command_and_topic_is_documented():
    from viscover_ros.cli import build_parser
    from viscover_ros.ros.topics import recorded_topics

    parser = build_parser()
    sub = next(a for a in parser._actions if a.__class__.__name__ == '_SubParsersAction')
    for name in sub.choices:
        assert f'viscover {name}' in README, name
    for topic, type_name in recorded_topics(1):
        shown = topic.replace('/robot_0/', '/robot_<i>/')
        assert f'`{shown}`' in README, topic
        assert type_name.replace('/msg/', '/') in README, type_name
    assert '`/coverage/next_goal`' in README and 'viscover_interfaces/srv/NextGoal' in README
