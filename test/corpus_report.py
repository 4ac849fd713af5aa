"""A pytest plugin: a corpus of cases run by one parametrised test, reported apart from the test
count in one line at the end of the session.

A test module registers its corpus (``register``: a title, the test function's name, and each
case's expected outcome, 'ok' or 'error') and loads this plugin with
``pytest_plugins = ['corpus_report']``. Each case's result is taken from its report; the line
says how many cases ran, how many were refused (exit 2, one line) and accepted (exit 0) as
expected, which were skipped, and names the first few that were not as expected.

PYTEST_DONT_REWRITE: the module has no asserts, and its test module imports it (to register)
before pytest loads it as a plugin, too late to rewrite it.
"""

from dataclasses import dataclass, field

import pytest

SHOWN = 5  # cases named when some fail


@dataclass
class Corpus:
    """One registered corpus: its title, test, expected outcomes and what each case gave."""

    title: str
    test: str
    expected: dict  # {case id: 'ok' | 'error'}
    param: str
    words: tuple = ('refused cleanly (one line, exit 2)', 'accepted (exit 0)')
    results: dict = field(default_factory=dict)  # {case id: 'passed' | 'failed' | 'skipped'}

    def line(self):
        """Return the summary line of the cases that ran."""
        ran = {cid: r for cid, r in self.results.items() if r != 'skipped'}
        failed = [cid for cid, r in ran.items() if r == 'failed']
        skipped = len(self.results) - len(ran)
        refused = sum(1 for cid in ran if self.expected.get(cid) != 'ok')
        text = f'{self.title}: {len(ran)} cases'
        if failed:
            text += (f', {len(failed)} NOT as expected: {", ".join(failed[:SHOWN])}'
                     + (' ...' if len(failed) > SHOWN else ''))
        else:
            text += (f', all as expected: {refused} {self.words[0]}, '
                     f'{len(ran) - refused} {self.words[1]}')
        if skipped:
            text += f'; {skipped} skipped'
        return text


_CORPORA = {}  # {test function name: Corpus}


def register(title, test, expected, param='case_id', words=None):
    """Register a corpus: ``test`` (a function name) runs each case of ``expected`` ({case id:
    'ok' or 'error'}), the case id being its parameter ``param``; words: what the line calls
    the cases expected to be refused and to be accepted."""
    _CORPORA[test] = Corpus(title, test, dict(expected), param,
                            *([tuple(words)] if words else []))


@pytest.hookimpl(wrapper=True)
def pytest_runtest_makereport(item, call):
    report = yield
    corpus = _CORPORA.get(getattr(item, 'originalname', None))
    callspec = getattr(item, 'callspec', None)
    if corpus is not None and callspec is not None and corpus.param in callspec.params:
        cid = callspec.params[corpus.param]
        before = corpus.results.get(cid)
        if report.failed:
            corpus.results[cid] = 'failed'
        elif report.skipped and before is None:
            corpus.results[cid] = 'skipped'
        elif report.when == 'call' and before is None:
            corpus.results[cid] = 'passed'
    return report


def pytest_terminal_summary(terminalreporter):
    for corpus in _CORPORA.values():
        if corpus.results:
            terminalreporter.write_line(corpus.line())
