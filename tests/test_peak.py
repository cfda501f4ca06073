"""bench.experiments.peak: the peak of a command run in a process of its own, its exit code, and
the limit past which it is killed."""

import math
import sys

from bench.experiments.peak import measured


def test_the_peak_is_the_commands_own_and_its_exit_code_is_passed_on():
    seconds, small, code, _ = measured([sys.executable, "-c", "import sys; sys.exit(3)"])
    assert code == 3 and seconds > 0
    _, big, code, _ = measured([sys.executable, "-c", "b = bytearray(300 * 2**20); b[::4096] = b'x' * len(b[::4096])"])
    assert code == 0 and big > small + 250  # 300 MiB touched, not the measurer's own floor


def test_a_command_past_its_limit_is_killed_and_its_peak_so_far_kept():
    seconds, peak, code, _ = measured([sys.executable, "-c", "import time; time.sleep(60)"], limit=1.0)
    assert code is None and seconds < 30 and peak > 0 and not math.isnan(peak)


def test_standard_error_is_returned_for_the_message_of_a_failure():
    *_, code, err = measured([sys.executable, "-c", "raise SystemExit('no such file: x.txt')"])
    assert code == 1 and "no such file: x.txt" in err


def test_the_command_gets_the_variables_given_and_this_process_keeps_its_own():
    import os

    said = "import os, sys; sys.exit(0 if os.environ.get('PEAK_PROBE') == 'yes' and 'PATH' in os.environ else 4)"
    *_, code, _ = measured([sys.executable, "-c", said], env={"PEAK_PROBE": "yes"})
    assert code == 0 and "PEAK_PROBE" not in os.environ
