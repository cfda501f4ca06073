"""Every case of the bad-input corpus (tests/data/bad_inputs, MANIFEST.csv) through the command
line, as a user would meet it: exit 2 and one short line on stderr naming the file and line,
saying what is wrong, without a traceback. TUM files have no command that reads them, so their
cases go through `read_tum` and the command line's own formatting of an error. The corpus's
reading and the judge are `bench.experiments.reliability`'s, which `vslam-bench reliability`
runs in fresh processes."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.cli import main as cli
from bench.cli.exits import BAD_INPUT, PROG
from bench.core.errors import DataError
from bench.data.parsing import LANDMARK_ID, Record, quote, read_lines
from bench.data.tum import read_tum
from bench.experiments import reliability
from bench.experiments.reliability import CORPUS, ERROR, CorpusCase, bad_input_problems, corpus_cases, corpus_script

corpus = corpus_script(CORPUS)
CASES = corpus_cases(CORPUS)


def test_the_corpus_is_what_its_script_writes() -> None:
    """MANIFEST.csv and the files are make_corpus.py's output (re-run it after editing a case),
    and every file of the directory belongs to a case."""
    assert CASES == [CorpusCase(**c.row()) for c in corpus.CASES]
    written = {name: data for c in corpus.CASES for name, data in c.files.items()}
    for name, data in written.items():
        assert (CORPUS / name).read_bytes() == data, name
    on_disk = {p.name for p in CORPUS.iterdir() if p.is_file()} - {"MANIFEST.csv", "make_corpus.py"}
    assert on_disk == set(written)
    assert sum(1 for c in corpus.CASES if c.files) >= 60
    assert {c.format for c in corpus.CASES} == {"dlr", "g2d", "g2o", "tum"}


def test_the_judges_promise_is_the_command_lines() -> None:
    """The reliability experiment states the promise on its own (it may not import the command
    line): it must be the command line's."""
    assert ERROR == f"{PROG}: error: " and reliability.BAD_INPUT == BAD_INPUT


def check(case: CorpusCase, directory: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """The case read as the user meets it (TUM: `read_tum` and the boundary's formatting), judged."""
    path, named = case.paths(directory)
    out = tmp_path / "out"
    if case.format == "tum":
        with pytest.raises(DataError) as info:
            read_tum(path)
        message = cli.user_error(info.value)
        assert message is not None  # the boundary takes it for bad input, not a bug
        err = f"{ERROR}{message}\n"
        problems = bad_input_problems(case, named, err, exit_code=None)
    else:
        code = cli.main(["run", "--dataset", f"{case.format}:{path}", "--estimator", "ekf", "--no-rerun",
                         "--progress", "never", "--out", str(out)])
        captured = capsys.readouterr()
        err = captured.err
        problems = bad_input_problems(case, named, err, exit_code=code, stdout=captured.out, wrote=out.exists())
    assert not problems, f"{problems}: {err[:500]}"


SMALL = [c for c in CASES if not c.generated]
LARGE = [c for c in CASES if c.generated]


@pytest.mark.parametrize("case", SMALL, ids=[c.case for c in SMALL])
def test_small_case(case: CorpusCase, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    check(case, CORPUS, tmp_path, capsys)


@pytest.mark.parametrize("case", LARGE, ids=[c.case for c in LARGE])
def test_large_case(case: CorpusCase, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A 1 MB line, built here rather than committed: the message quotes 60 characters of it."""
    corpus.build(case.file, tmp_path)
    check(case, tmp_path, tmp_path, capsys)


# --- the one grammar, token by token ---------------------------------------------------------------
def field_of(token: str) -> Record:
    return Record("f.txt", 7, "TAG", {"v": token})


@pytest.mark.parametrize("token, value", [("1", 1.0), ("-0", -0.0), ("+1.5", 1.5), ("1.", 1.0), (".5", 0.5),
                                          ("1e3", 1e3), ("1E-3", 1e-3), ("-2.5e+2", -250.0), ("007", 7.0),
                                          ("1e-400", 0.0), ("0.1", 0.1)])
def test_a_number_of_the_grammar_reads_as_float_reads_it(token: str, value: float) -> None:
    got = field_of(token).number("v")
    assert got == value and str(got) == str(value)  # the sign of zero too


@pytest.mark.parametrize("token", ["0_5", "1_000.0", "\u0665", "\u0661\u0662", "\uff11", "\u00bd", "nan", "-inf",
                                   "Infinity", "0x10", "0x1p-3", " 1", "1\u00a0", "\u20031", "1e", "e1", ".", "+", "",
                                   "1.5.2", "1,5", "--1", "1e1.5", "1d3", "1\x00"])
def test_anything_else_is_not_a_number(token: str) -> None:
    with pytest.raises(DataError, match=r"^f\.txt:7: TAG: field v is not (a number|finite): '") as info:
        field_of(token).number("v")
    assert len(str(info.value)) < 120


@pytest.mark.parametrize("token, value", [("0", 0), ("+5", 5), ("-0", 0), ("007", 7), (str(2**56 - 1), 2**56 - 1)])
def test_an_id_of_the_grammar_reads(token: str, value: int) -> None:
    assert field_of(token).identifier("v", LANDMARK_ID) == value


@pytest.mark.parametrize("token, pattern", [("5.0", "not an integer"), ("1_0", "not an integer"),
                                            ("\u0665", "not an integer"), ("0x5", "not an integer"),
                                            (" 5", "not an integer"), ("", "not an integer"),
                                            ("-1", r"outside 0\.\.2\*\*56 - 1"), (str(2**56), "outside"),
                                            ("0" * 30 + "1", None), ("9" * 5000, r"\(5000 characters\), outside")])
def test_an_id_outside_the_grammar_or_its_range_is_refused(token: str, pattern: str | None) -> None:
    """Leading zeros do not count against the range; 5000 digits (past int()'s 4300-digit limit)
    are out of range, not a crash."""
    if pattern is None:
        assert field_of(token).identifier("v", LANDMARK_ID) == 1
        return
    with pytest.raises(DataError, match=pattern):
        field_of(token).identifier("v", LANDMARK_ID)


@pytest.mark.parametrize("text, shown", [("abc", "'abc'"), ("a" * 60, "'" + "a" * 60 + "'"),
                                         ("a" * 61, "'" + "a" * 60 + "'... (61 characters)"),
                                         ("\u0665", "'\\u0665'"), ("é" * 20, "'" + "\\xe9" * 15 + "'... (20 characters)")])
def test_quote_is_exact_and_short(text: str, shown: str) -> None:
    assert quote(text) == shown


def test_a_bad_byte_is_placed_by_line_and_character_column(tmp_path: Path) -> None:
    """Column in characters: the two-byte é before the bad byte counts once."""
    path = tmp_path / "f.txt"
    path.write_bytes("a\n\n# \u00e9t\u00e9 ".encode() + b"\xff\n")
    with pytest.raises(DataError) as info:
        list(read_lines(path))
    assert str(info.value) == f"{path}:3: not UTF-8 text (byte 0xff at column 7)"


def test_lines_end_at_newline_only(tmp_path: Path) -> None:
    """CRLF reads; a form feed, a vertical tab or U+2028 is no line break (so the line numbers are
    an editor's), a tab separates fields, a leading byte-order mark is dropped."""
    path = tmp_path / "f.txt"
    path.write_bytes(b"\xef\xbb\xbfA 1\r\n# \x0c \xe2\x80\xa8 x\nB\t2  3\n")
    assert list(read_lines(path)) == [(1, ["A", "1"]), (3, ["B", "2", "3"])]
