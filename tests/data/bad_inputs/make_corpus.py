"""The bad-input corpus: every case is one valid file of its format with one thing wrong.

Run `python tests/data/bad_inputs/make_corpus.py` to (re)write the small files and MANIFEST.csv
beside it; tests/test_bad_inputs.py checks that they are what this script writes, runs each
through the command line and builds the large cases (a 1 MB line) at run time with `build`.

MANIFEST.csv, one row per case:
- case: the file given to the loader (beside this script), or `generated:NAME` for a large case;
- format: dlr (`run --dataset dlr:PATH`), g2d (`run --dataset g2d:PATH`), g2o (`run --dataset
  g2o:PATH`) or tum
  (`bench.data.tum.read_tum`: no command reads a TUM file);
- names: the file the error must name when it is not the case's own (a companion `.truth`);
- line: the line the error must name, empty for an error about the whole file;
- fragment: text the one-line error must contain;
- what: the case in words.
"""

from __future__ import annotations

import csv
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
MANIFEST = HERE / "MANIFEST.csv"
COLUMNS = ("case", "format", "names", "line", "fragment", "what")
MEGABYTE = 1 << 20

# One valid line of each kind; a case changes one field of one of them.
STEP = "STEP img.0000.pgm 0.001 -0.15 0.01 1.6e-05 -2e-09 1.4e-05 2.1e-05 -4e-08 0.00026"
LANDMARK = "LANDMARK_C -0.25 -3.1 0.93 0.0017 0.00016 0.0037 4"
ODOMETRY = "ODOMETRY 0 1 0.1 0 0 0.01 0 0 0.01 0 0.01"
G2D_LANDMARK = "LANDMARK 1 7 1 2 0.4 0 0.4"
EDGE = "EDGE_SE2 0 1 0.1 0 0 100 0 0 100 0 100"
SIGHTING = "EDGE_SE2_XY 1 7 1 2 2.5 0 2.5"
TUM = "0 0 0 0 0 0 0 1"
TUM_NEXT = "1 0.5 0.1 0 0 0 0.1 0.995"



def field_set(line: str, index: int, value: str) -> str:
    """`line` with its field `index` (0: the tag) set to `value`."""
    tokens = line.split(" ")
    tokens[index] = value
    return " ".join(tokens)


@dataclass(frozen=True)
class Case:
    """One bad input: its files (name -> bytes), where its error points and what it says."""

    name: str
    format: str
    files: dict[str, bytes]
    line: int | None
    fragment: str
    what: str
    names: str = ""  # the file the error names, when not `name`
    build: Callable[[Path], None] | None = field(default=None, compare=False)  # large cases only

    def row(self) -> dict[str, str]:
        case = f"generated:{self.name}" if self.build else self.name
        line = "" if self.line is None else str(self.line)
        return dict(case=case, format=self.format, names=self.names, line=line, fragment=self.fragment,
                    what=self.what)


def text(what: str, *lines: str, header: bool = True) -> bytes:
    """A file of `lines` (UTF-8, one "\\n" each), after a comment saying `what` unless not `header`."""
    body = ([f"# bad input: {what}"] if header else []) + list(lines)
    return ("\n".join(body) + "\n").encode()


CASES: list[Case] = []


def case(name: str, fmt: str, lines: list[str] | bytes, line: int | None, fragment: str, what: str,
         **extra) -> None:
    """Add a case; `lines` after a header comment (so a first data line is line 2), or raw bytes."""
    data = lines if isinstance(lines, bytes) else text(what, *lines)
    CASES.append(Case(name, fmt, {name: data, **extra.pop("files", {})}, line, fragment, what, **extra))


# --- DLR: the structure of a line ---------------------------------------------------------------
case("dlr_truncated_step.txt", "dlr", [STEP.rsplit(" ", 2)[0]], 2,
     "STEP: truncated line, 8 of 10 fields (missing: cYPhi, cPhiPhi)", "a STEP line two fields short")
case("dlr_step_tag_only.txt", "dlr", ["STEP"], 2, "STEP: truncated line, 0 of 10 fields", "a STEP tag alone")
case("dlr_truncated_landmark.txt", "dlr", [STEP, LANDMARK.rsplit(" ", 1)[0]], 3,
     "LANDMARK_C: truncated line, 6 of 7 fields (missing: ID)", "a landmark line without its ID")
case("dlr_extra_field_step.txt", "dlr", [STEP + " 7"], 2, "STEP: 1 field(s) too many after cPhiPhi: '7'",
     "a STEP line with a field too many")
case("dlr_extra_field_landmark.txt", "dlr", [STEP, LANDMARK + " 5 6"], 3,
     "LANDMARK_C: 2 field(s) too many after ID: '5 6'", "a landmark line with two fields too many")
case("dlr_trailing_comment.txt", "dlr", [STEP + " # odometry"], 2, "2 field(s) too many after cPhiPhi",
     "a comment after the data (comments are whole lines)")
case("dlr_unknown_tag.txt", "dlr", [STEP, "ODOMETRY 1 2 3"], 3, "unknown tag 'ODOMETRY' (expected one of STEP",
     "a tag of another format")
case("dlr_lowercase_tag.txt", "dlr", [STEP.lower()], 2, "unknown tag 'step'", "a tag in lower case")
case("dlr_comma_separated.txt", "dlr", [STEP.replace(" ", ",")], 2, "unknown tag 'STEP,img.0000.pgm,0.001,",
     "fields separated by commas")

# --- DLR: numbers outside the grammar -------------------------------------------------------------
case("dlr_underscore_number.txt", "dlr", [field_set(STEP, 3, "-0_15")], 2, "field dY is not a number: '-0_15'",
     "an underscore in a number (float() reads -0_15 as -15.0)")
case("dlr_arabic_indic_digits.txt", "dlr", [STEP, field_set(LANDMARK, 1, "\u0665")], 3,
     "field pX is not a number: '\\u0665'", "an Arabic-Indic digit five (float() reads it as 5.0)")
case("dlr_fullwidth_digits.txt", "dlr", [STEP, field_set(LANDMARK, 2, "-\uff13.1")], 3,
     "field pY is not a number: '-\\uff13.1'", "a full-width digit three")
case("dlr_nbsp_after_number.txt", "dlr", [field_set(STEP, 4, "0.01\u00a0")], 2,
     "field dPhi is not a number: '0.01\\xa0'", "a no-break space after a number (float() strips it)")
case("dlr_nul_in_number.txt", "dlr", [field_set(STEP, 2, "0.0\x0001")], 2, "field dX is not a number: '0.0\\x0001'",
     "a NUL byte inside a number")
case("dlr_hex_float.txt", "dlr", [field_set(STEP, 2, "0x1p-3")], 2, "field dX is not a number: '0x1p-3'",
     "a hexadecimal float")
case("dlr_comma_decimal.txt", "dlr", [STEP, field_set(LANDMARK, 3, "0,93")], 3,
     "field quality is not a number: '0,93'", "a decimal comma")
case("dlr_double_sign.txt", "dlr", [field_set(STEP, 3, "--0.15")], 2, "field dY is not a number: '--0.15'",
     "two signs")
case("dlr_dot_only.txt", "dlr", [field_set(STEP, 2, ".")], 2, "field dX is not a number: '.'", "a lone point")
case("dlr_exponent_without_digits.txt", "dlr", [field_set(STEP, 5, "1.6e")], 2,
     "field cXX is not a number: '1.6e'", "an exponent without digits")
case("dlr_text_number.txt", "dlr", [field_set(STEP, 3, "-0.1x5")], 2, "field dY is not a number: '-0.1x5'",
     "a letter inside a number")
case("dlr_nan.txt", "dlr", [STEP, field_set(LANDMARK, 2, "nan")], 3, "field pY is not finite: 'nan'", "a NaN")
case("dlr_signed_nan.txt", "dlr", [field_set(STEP, 2, "-NaN")], 2, "field dX is not finite: '-NaN'",
     "a signed NaN in capitals")
case("dlr_inf.txt", "dlr", [field_set(STEP, 10, "inf")], 2, "field cPhiPhi is not finite: 'inf'",
     "an infinite variance")
case("dlr_infinity.txt", "dlr", [field_set(STEP, 2, "-Infinity")], 2, "field dX is not finite: '-Infinity'",
     "minus infinity spelled out")
case("dlr_overflow.txt", "dlr", [STEP, field_set(LANDMARK, 4, "1e400")], 3,
     "field cXX is '1e400', beyond the range of a double", "a number that overflows to infinity")

# --- DLR: ids -------------------------------------------------------------------------------------
case("dlr_id_decimal.txt", "dlr", [STEP, field_set(LANDMARK, 7, "4.5")], 3, "field ID is not an integer: '4.5'",
     "a fractional landmark id")
case("dlr_id_exponent.txt", "dlr", [STEP, field_set(LANDMARK, 7, "4e0")], 3, "field ID is not an integer: '4e0'",
     "a landmark id with an exponent")
case("dlr_id_underscore.txt", "dlr", [STEP, field_set(LANDMARK, 7, "1_000")], 3,
     "field ID is not an integer: '1_000'", "an underscore in a landmark id (int() reads 1000)")
case("dlr_id_arabic_indic.txt", "dlr", [STEP, field_set(LANDMARK, 7, "\u0664")], 3,
     "field ID is not an integer: '\\u0664'", "an Arabic-Indic digit four as landmark id")
case("dlr_id_2pow63.txt", "dlr", [STEP, field_set(LANDMARK, 7, str(2**63))], 3,
     f"field ID is '{2**63}', outside 0..2**56 - 1", "landmark id 2**63 (an OverflowError before)")
case("dlr_id_2pow56.txt", "dlr", [STEP, field_set(LANDMARK, 7, str(2**56))], 3,
     f"field ID is '{2**56}', outside 0..2**56 - 1 (a GTSAM key's 56-bit index)",
     "landmark id 2**56, one past what a GTSAM symbol holds")
case("dlr_id_negative.txt", "dlr", [STEP, field_set(LANDMARK, 7, "-1")], 3, "field ID is '-1', outside 0..",
     "a negative landmark id")
case("dlr_id_hundred_digits.txt", "dlr", [STEP, field_set(LANDMARK, 7, "9" * 100)], 3,
     "'... (100 characters), outside 0..", "a landmark id of 100 digits")

# --- DLR: values outside their domain -------------------------------------------------------------
case("dlr_quality_above_one.txt", "dlr", [STEP, field_set(LANDMARK, 3, "1.5")], 3,
     "field quality is 1.5, outside 0..1", "a quality above 1")
case("dlr_quality_negative.txt", "dlr", [STEP, field_set(LANDMARK, 3, "-0.1")], 3,
     "field quality is -0.1, outside 0..1", "a negative quality")
case("dlr_step_cov_negative.txt", "dlr", [field_set(STEP, 10, "-0.00026")], 2,
     "STEP covariance (cXX cXY cYY cXPhi cYPhi cPhiPhi): Odometry.cov: not positive definite",
     "a negative variance of dPhi")
case("dlr_step_cov_zero.txt", "dlr", ["STEP img.0000.pgm 0.001 -0.15 0.01 0 0 0 0 0 0"], 2,
     "Odometry.cov: not positive definite", "an all-zero odometry covariance")
case("dlr_landmark_cov_not_pd.txt", "dlr", [STEP, field_set(LANDMARK, 5, "0.16")], 3,
     "LANDMARK_C covariance (cXX cXY cYY): Observation.cov: not positive definite",
     "a landmark covariance whose correlation exceeds 1")

# --- DLR: whole files -----------------------------------------------------------------------------
case("dlr_empty.txt", "dlr", b"", None, "the file is empty", "an empty file")
case("dlr_blank.txt", "dlr", b"  \n\t\n\r\n", None, "the file is empty", "only blank lines")
case("dlr_only_comments.txt", "dlr", ["# STEP img 0 0 0 1 0 1 0 0 1"], None, "no STEP line", "only comments")
case("dlr_landmarks_without_step.txt", "dlr", [LANDMARK], None, "no STEP line", "landmark lines and no STEP")
case("dlr_latin1_comment.txt", "dlr", b"# caf\xe9 (Latin-1)\n" + STEP.encode() + b"\n", 1,
     "not UTF-8 text (byte 0xe9 at column 6)", "a Latin-1 byte in a comment")
case("dlr_bad_byte_in_field.txt", "dlr", text("a 0xff byte in a field", STEP) + LANDMARK.replace("-3.1", "-3.\xff1")
     .encode("latin-1") + b"\n", 3, "not UTF-8 text (byte 0xff at column 21)", "a 0xff byte inside a number")
case("dlr_cut_utf8.txt", "dlr", text("a character cut at the end", STEP) + b"# \xc3", 3,
     "not UTF-8 text (byte 0xc3 at column 3)", "a two-byte character cut by the end of the file")
case("dlr_utf16.txt", "dlr", (STEP + "\n").encode("utf-16"), 1, "not UTF-8 text (byte 0xff at column 1)",
     "a UTF-16 file")
case("dlr_crlf_bad_number.txt", "dlr", text("CRLF line ends", STEP, field_set(LANDMARK, 1, "x")).replace(b"\n", b"\r\n"),
     3, "field pX is not a number: 'x'", "CRLF line ends (read) and a bad number on line 3")
case("dlr_form_feed_line_count.txt", "dlr", b"# a form feed \x0c inside a comment\n"
     + f"{STEP}\n{field_set(LANDMARK, 7, 'four')}\n".encode(), 3, "field ID is not an integer: 'four'",
     "a form feed (a line break to str.splitlines) must not shift the line numbers")
case("dlr_bom_then_bad.txt", "dlr", b"\xef\xbb\xbf" + text("a byte-order mark (read)", STEP, field_set(STEP, 1, "")),
     3, "STEP: truncated line, 9 of 10 fields", "a byte-order mark, then a STEP without its image")
case("dlr_vertical_tab_separator.txt", "dlr", [STEP.replace(" -0.15 ", " -0.15\x0b")], 2,
     "STEP: truncated line, 9 of 10 fields", "a vertical tab between fields (only spaces and tabs separate)")

# --- DLR: the companion truth file ----------------------------------------------------------------
for truth_name, truth_lines, truth_line, fragment, what in [
    ("count", ["TRUTH 0 0 0"], None, "1 TRUTH lines for 1 STEPs (expected 2, one per pose)", "one TRUTH line too few"),
    ("prior_not_pd", ["PRIOR 0 0 0 1 0 0 -1 0 1"], 2, "PRIOR: covariance (c11 c12 c13 c22 c23 c33) is not positive",
     "a prior covariance with a negative variance"),
    ("duplicate_landmark", ["LANDMARK_TRUTH 1 0 0", "LANDMARK_TRUTH 1 2 2"], 3, "LANDMARK_TRUTH: landmark 1 given twice",
     "a landmark truth given twice"),
    ("landmark_id_2pow63", [f"LANDMARK_TRUTH {2**63} 0 0"], 2, f"field id is '{2**63}', outside 0..",
     "a landmark truth id of 2**63"),
    ("nan", ["TRUTH 0 0 0", "TRUTH nan 0 0"], 3, "TRUTH: field x is not finite: 'nan'", "a NaN in the truth"),
    ("underscore", ["TRUTH 0 0 0", "TRUTH 1_0 0 0"], 3, "TRUTH: field x is not a number: '1_0'",
     "an underscore in the truth"),
    ("unknown_tag", ["GROUND 1 2"], 2, "unknown tag 'GROUND' (expected one of PRIOR, TRUTH, LANDMARK_TRUTH)",
     "an unknown tag in the truth file"),
    ("truncated", ["TRUTH 0 0 0", "TRUTH 1 0"], 3, "TRUTH: truncated line, 2 of 3 fields (missing: theta)",
     "a truncated TRUTH line"),
]:
    name = f"dlr_truth_{truth_name}.txt"
    case(name, "dlr", [STEP], truth_line, fragment, f"companion truth file: {what}",
         files={f"{name}.truth": text(what, *truth_lines)}, names=f"{name}.truth")
case("dlr_truth_empty.txt", "dlr", [STEP], None, "the file is empty", "companion truth file: empty",
     files={"dlr_truth_empty.txt.truth": b""}, names="dlr_truth_empty.txt.truth")
case("dlr_truth_bad_byte.txt", "dlr", [STEP], 3, "not UTF-8 text (byte 0x80 at column 7)",
     "companion truth file: a stray continuation byte", files={"dlr_truth_bad_byte.txt.truth":
                                                               text("bad byte", "TRUTH 0 0 0") + b"TRUTH \x80 0 0\n"},
     names="dlr_truth_bad_byte.txt.truth")

# --- g2d (gtsam's ODOMETRY / LANDMARK lines, Victoria Park's format) --------------------------------
case("g2d_truncated.txt", "g2d", [ODOMETRY.rsplit(" ", 1)[0]], 2,
     "ODOMETRY: truncated line, 10 of 11 fields (missing: c_tt)", "an ODOMETRY line a field short")
case("g2d_truncated_landmark.txt", "g2d", [ODOMETRY, "LANDMARK 1 7 1 2"], 3,
     "LANDMARK: truncated line, 4 of 7 fields (missing: c_xx, c_xy, c_yy)", "a LANDMARK line without covariance")
case("g2d_extra_field.txt", "g2d", [ODOMETRY + " 5"], 2, "ODOMETRY: 1 field(s) too many after c_tt: '5'",
     "an ODOMETRY line with a field too many")
case("g2d_pose_id_decimal.txt", "g2d", [field_set(ODOMETRY, 1, "0.0")], 2, "field from is not an integer: '0.0'",
     "a pose id written as a decimal")
case("g2d_pose_id_negative.txt", "g2d", [field_set(ODOMETRY, 1, "-1")], 2,
     "field from is '-1', outside 0..2**64 - 1 (gtsam's unsigned 64-bit keys)", "a negative pose id")
case("g2d_pose_id_2pow64.txt", "g2d", [field_set(ODOMETRY, 2, str(2**64))], 2,
     f"field to is '{2**64}', outside 0..2**64 - 1", "a pose id of 2**64")
case("g2d_pose_id_plus_underscore.txt", "g2d", [field_set(ODOMETRY, 2, "+1_0")], 2,
     "field to is not an integer: '+1_0'", "an underscore in a pose id")
case("g2d_landmark_id_2pow63.txt", "g2d", [ODOMETRY, field_set(G2D_LANDMARK, 2, str(2**63))], 3,
     f"LANDMARK: field landmark is '{2**63}', outside 0..2**56 - 1", "a landmark id of 2**63")
case("g2d_landmark_id_negative.txt", "g2d", [ODOMETRY, field_set(G2D_LANDMARK, 2, "-7")], 3,
     "field landmark is '-7', outside 0..", "a negative landmark id")
case("g2d_landmark_id_unicode.txt", "g2d", [ODOMETRY, field_set(G2D_LANDMARK, 2, "\u0967")], 3,
     "field landmark is not an integer: '\\u0967'", "a Devanagari digit one as landmark id")
case("g2d_underscore.txt", "g2d", [field_set(ODOMETRY, 3, "0_1")], 2, "field dx is not a number: '0_1'",
     "an underscore in a number")
case("g2d_nan.txt", "g2d", [field_set(ODOMETRY, 5, "nan")], 2, "field dtheta is not finite: 'nan'", "a NaN")
case("g2d_inf.txt", "g2d", [ODOMETRY, field_set(G2D_LANDMARK, 3, "+inf")], 3, "field x is not finite: '+inf'",
     "an infinite landmark position")
case("g2d_unicode_digit.txt", "g2d", [field_set(ODOMETRY, 4, "\u0660.5")], 2, "field dy is not a number: '\\u0660.5'",
     "an Arabic-Indic digit zero")
case("g2d_empty_exponent.txt", "g2d", [field_set(ODOMETRY, 6, "1e+")], 2, "field c_xx is not a number: '1e+'",
     "an exponent sign without digits")
case("g2d_not_pd.txt", "g2d", [field_set(ODOMETRY, 9, "-0.01")], 2, "ODOMETRY: Odometry.cov: not positive definite",
     "a negative variance")
case("g2d_landmark_cov_not_pd.txt", "g2d", [ODOMETRY, field_set(G2D_LANDMARK, 6, "0.5")], 3,
     "LANDMARK: Observation.cov: not positive definite", "a landmark covariance with correlation above 1")
case("g2d_broken_chain.txt", "g2d", [ODOMETRY, field_set(field_set(ODOMETRY, 1, "5"), 2, "6")], 3,
     "ODOMETRY: pose 5 does not continue the path (expected the last pose, 1)", "a gap in the pose chain")
case("g2d_revisited_pose.txt", "g2d", [ODOMETRY, field_set(field_set(ODOMETRY, 1, "1"), 2, "0")], 3,
     "ODOMETRY: pose 0 is already on the path (at index 0)", "a step back to the first pose id")
case("g2d_self_loop.txt", "g2d", [field_set(ODOMETRY, 2, "0")], 2, "ODOMETRY: pose 0 is already on the path",
     "a step from a pose to itself")
case("g2d_landmark_off_path.txt", "g2d", [ODOMETRY, field_set(G2D_LANDMARK, 1, "9")], 3,
     "LANDMARK: pose 9 is not on the path", "a landmark seen from a pose the path never reaches")
case("g2d_unknown_tag.txt", "g2d", ["VERTEX_SE2 0 0 0 0", ODOMETRY], 2,
     "unknown tag 'VERTEX_SE2' (expected one of ODOMETRY, LANDMARK)", "a g2o vertex line")
case("g2d_empty.txt", "g2d", b"", None, "the file is empty", "an empty file")
case("g2d_only_landmarks.txt", "g2d", [G2D_LANDMARK], None, "no ODOMETRY line", "landmarks without odometry")
case("g2d_bad_byte.txt", "g2d", text("a 0xfe byte", ODOMETRY) + b"LANDMARK 1 7 1 2 0.4 0 0.4 \xfe\n", 3,
     "not UTF-8 text (byte 0xfe at column 28)", "a 0xfe byte at the end of a line")

# --- g2o (2-D poses and landmarks) -------------------------------------------------------------------
case("g2o_truncated_edge.txt", "g2o", [EDGE.rsplit(" ", 1)[0]], 2,
     "EDGE_SE2: truncated line, 10 of 11 fields (missing: I33)", "an EDGE_SE2 line a field short")
case("g2o_truncated_landmark2.txt", "g2o", [EDGE, "LANDMARK2 1 7 1 2"], 3,
     "LANDMARK2: truncated line, 4 of 7 fields (missing: I11, I12, I22)", "a LANDMARK2 line without information")
case("g2o_extra_field_vertex.txt", "g2o", ["VERTEX_SE2 0 0 0 0 1", EDGE], 2,
     "VERTEX_SE2: 1 field(s) too many after theta: '1'", "a VERTEX_SE2 line with a field too many")
case("g2o_nan.txt", "g2o", [field_set(EDGE, 5, "nan")], 2, "EDGE_SE2: field dtheta is not finite: 'nan'", "a NaN")
case("g2o_landmark_id_2pow56.txt", "g2o", [EDGE, field_set(SIGHTING, 2, str(2**56))], 3,
     f"EDGE_SE2_XY: field landmark is '{2**56}', outside 0..2**56 - 1", "a landmark id of 2**56")
case("g2o_information_not_pd.txt", "g2o", [field_set(EDGE, 6, "-100")], 2,
     "EDGE_SE2: information (I11 I12 I13 I22 I23 I33) is not symmetric positive definite",
     "a negative information on dx")
case("g2o_sighting_information_not_pd.txt", "g2o", [EDGE, field_set(SIGHTING, 6, "5")], 3,
     "EDGE_SE2_XY: information (I11 I12 I22) is not symmetric positive definite",
     "a sighting's information with a correlation above 1")
case("g2o_loop_closure.txt", "g2o", [EDGE, field_set(field_set(EDGE, 1, "1"), 2, "2"),
                                     field_set(field_set(EDGE, 1, "2"), 2, "0")], 4,
     "EDGE_SE2: pose 0 is already on the path (at index 0): a loop closure between poses 2 and 0",
     "a loop closure back to the first pose")
case("g2o_broken_chain.txt", "g2o", [EDGE, field_set(field_set(EDGE, 1, "5"), 2, "6")], 3,
     "EDGE_SE2: pose 5 does not continue the path (expected the last pose, 1)", "a gap in the pose chain")
case("g2o_id_declared_twice.txt", "g2o", ["VERTEX_SE2 7 0 0 0", "VERTEX_XY 7 1 2", EDGE], 3,
     "VERTEX_XY: id 7 is declared again (first by VERTEX_SE2 at line 2)", "one id declared a pose and a landmark")
case("g2o_landmark_is_a_pose.txt", "g2o", ["VERTEX_SE2 7 0 0 0", EDGE, SIGHTING], 4,
     "EDGE_SE2_XY: landmark 7 is declared by VERTEX_SE2 at line 2", "a sighting of a declared pose")
case("g2o_pose_is_a_landmark.txt", "g2o", ["VERTEX_XY 1 2 2", EDGE], 3,
     "EDGE_SE2: pose 1 is declared by VERTEX_XY at line 2", "an edge to a declared landmark")
case("g2o_landmark_off_path.txt", "g2o", [EDGE, field_set(SIGHTING, 1, "9")], 3,
     "EDGE_SE2_XY: pose 9 is not on the path", "a landmark seen from a pose the path never reaches")
case("g2o_3d_vertex.txt", "g2o", ["VERTEX_SE3:QUAT 0 0 0 0 0 0 0 1", EDGE], 2,
     "unknown tag 'VERTEX_SE3:QUAT' (expected one of VERTEX_SE2, VERTEX_XY, EDGE_SE2, EDGE_SE2_XY, LANDMARK2)",
     "a 3-D vertex")
case("g2o_only_vertices.txt", "g2o", ["VERTEX_SE2 0 0 0 0"], None, "no EDGE_SE2 line", "a vertex without edges")
case("g2o_empty.txt", "g2o", b"", None, "the file is empty", "an empty file")

# --- TUM trajectories ---------------------------------------------------------------------------
case("tum_truncated.txt", "tum", [TUM, TUM_NEXT.rsplit(" ", 1)[0]], 3,
     "TUM pose: truncated line, 7 of 8 fields (missing: qw)", "a pose without qw")
case("tum_extra_field.txt", "tum", [TUM + " 9"], 2, "TUM pose: 1 field(s) too many after qw: '9'",
     "a pose with a field too many")
case("tum_comma_separated.txt", "tum", [TUM.replace(" ", ",")], 2, "TUM pose: truncated line, 1 of 8 fields",
     "fields separated by commas")
case("tum_underscore.txt", "tum", [TUM, field_set(TUM_NEXT, 1, "0_5")], 3, "field x is not a number: '0_5'",
     "an underscore in a number")
case("tum_unicode_digit.txt", "tum", [field_set(TUM, 0, "\u0661")], 2, "field timestamp is not a number: '\\u0661'",
     "an Arabic-Indic digit as timestamp")
case("tum_nan.txt", "tum", [TUM, field_set(TUM_NEXT, 6, "NaN")], 3, "field qz is not finite: 'NaN'",
     "a NaN in the quaternion")
case("tum_inf_timestamp.txt", "tum", [TUM, field_set(TUM_NEXT, 0, "inf")], 3, "field timestamp is not finite: 'inf'",
     "an infinite timestamp")
case("tum_zero_quaternion.txt", "tum", [field_set(TUM, 7, "0")], 2, "TUM pose: the quaternion is zero",
     "a zero quaternion")
case("tum_duplicate_timestamp.txt", "tum", [TUM, field_set(TUM_NEXT, 0, "0")], 3,
     "timestamp 0.0 does not follow 0.0 of line 2 (timestamps must increase)", "a repeated timestamp")
case("tum_decreasing_timestamp.txt", "tum", [field_set(TUM, 0, "5"), TUM_NEXT], 3,
     "timestamp 1.0 does not follow 5.0 of line 2", "a timestamp earlier than the one before")
case("tum_only_comments.txt", "tum", ["# timestamp x y z qx qy qz qw"], None, "no pose line", "only comments")
case("tum_empty.txt", "tum", b"", None, "the file is empty", "an empty file")
case("tum_bad_byte.txt", "tum", b"0 0 0 0 0 0 0 1\n1 0.5 \xc0\xaf 0 0 0 0 1\n", 2,
     "not UTF-8 text (byte 0xc0 at column 7)", "an overlong UTF-8 encoding of '/'")


# --- large cases, built at run time (a 1 MB line each) ----------------------------------------------
def large(name: str, fmt: str, make: Callable[[], bytes], line: int, fragment: str, what: str) -> None:
    """Add a case whose file `make()` builds when a test asks for it (see `build`)."""

    def write(directory: Path) -> None:
        (directory / name).write_bytes(make())

    CASES.append(Case(name, fmt, {}, line, fragment, what, build=write))


ONE_MB_DIGITS = "1" * MEGABYTE
TEN_ESCAPES = "\\u0665" * 10  # the quote of a million U+0665: its first 60 characters of escapes
large("dlr_megabyte_number.txt", "dlr", lambda: text("", field_set(STEP, 3, ONE_MB_DIGITS + "x")), 2,
      f"field dY is not a number: '{'1' * 60}'... ({MEGABYTE + 1} characters)", "a 1 MB token in a number field")
large("dlr_megabyte_decimal.txt", "dlr", lambda: text("", field_set(STEP, 3, ONE_MB_DIGITS)), 2,
      f"field dY is '{'1' * 60}'... ({MEGABYTE} characters), beyond the range of a double",
      "a 1 MB decimal number (overflows)")
large("dlr_megabyte_id.txt", "dlr", lambda: text("", STEP, field_set(LANDMARK, 7, ONE_MB_DIGITS)), 3,
      f"field ID is '{'1' * 60}'... ({MEGABYTE} characters), outside 0..", "a landmark id of a million digits")
large("dlr_megabyte_tag.txt", "dlr", lambda: text("", "S" * MEGABYTE + " 1 2"), 2,
      f"unknown tag '{'S' * 60}'... ({MEGABYTE} characters)", "a 1 MB tag")
large("dlr_megabyte_extra_fields.txt", "dlr", lambda: text("", STEP + " 7" * (MEGABYTE // 2)), 2,
      f"STEP: {MEGABYTE // 2} field(s) too many after cPhiPhi: '7 7 7", "half a million fields too many")
large("dlr_megabyte_bad_byte.txt", "dlr", lambda: text("", STEP) + b"#" + b"a" * MEGABYTE + b"\xff\n", 3,
      f"not UTF-8 text (byte 0xff at column {MEGABYTE + 2})", "a bad byte after a 1 MB comment")
large("g2d_megabyte_number.txt", "g2d", lambda: text("", field_set(ODOMETRY, 3, "9" * MEGABYTE + "_")), 2,
      f"field dx is not a number: '{'9' * 60}'... ({MEGABYTE + 1} characters)", "a 1 MB token in a number")
large("tum_megabyte_number.txt", "tum", lambda: text("", field_set(TUM, 1, "\u0665" * MEGABYTE)), 2,
      f"field x is not a number: '{TEN_ESCAPES}'... ({MEGABYTE} characters)",
      "a million Arabic-Indic digits (the quote is cut after its escapes)")


def build(name: str, directory: Path) -> Path:
    """Write the large case `name` into `directory`; its path."""
    (found,) = [c for c in CASES if c.name == name and c.build]
    found.build(directory)
    return directory / name


def main() -> None:
    """Write the small files and MANIFEST.csv beside this script."""
    for c in CASES:
        for name, data in c.files.items():
            (HERE / name).write_bytes(data)
    with MANIFEST.open("w", newline="", encoding="utf-8") as f:
        writer = csv.DictWriter(f, COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(c.row() for c in CASES)
    print(f"wrote {sum(len(c.files) for c in CASES)} files and {len(CASES)} cases to {HERE}", file=sys.stderr)


if __name__ == "__main__":
    main()
