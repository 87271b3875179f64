"""The socketcan tier: every ``socketcan``-marked test of tests/, on a real vcan0.

Not marked itself, so it runs in the normal suite. Where this kernel has SocketCAN the
marked tests run natively in this same session (conftest.py leaves them alone) and this
test has nothing to do. Elsewhere it boots a QEMU guest with virtme-ng (tests/vm.py) and
runs ``pytest -m socketcan tests/`` there, so a new ``@pytest.mark.socketcan`` test
anywhere under tests/ joins the tier without touching this file. In the guest
(CRANE_HIL_IN_GUEST=1) it skips, so it never recurses even without ``-m socketcan``.
"""

import pytest

from vm import guest_available, in_guest, run_in_guest, socketcan_available


def test_socketcan_tests_pass_in_guest(tmp_path, monkeypatch):
    if in_guest():
        pytest.skip("already in the QEMU guest")
    if socketcan_available():
        pytest.skip("socketcan tests run natively in this session")
    ok, missing = guest_available()
    if not ok:
        pytest.skip(f"no SocketCAN here and no QEMU guest: {missing}")
    # The UDP log the guest compares its vcan0 log with: made here, where it is fast (the
    # guest sees the host's /tmp read-only at the same path).
    from test_hil import REFERENCE_LOG_ENV, make_reference_log

    monkeypatch.setenv(REFERENCE_LOG_ENV, str(make_reference_log(tmp_path / "udp")))
    # A hang guard, not a timing check: the emulated guest is ~15x slower than the host.
    r = run_in_guest(["-m", "socketcan", "tests/", "-p", "no:cacheprovider", "-q"],
                     timeout_s=1800)
    print(f"guest boot {r.boot_s} s, total {r.total_s:.1f} s")
    assert r.error is None, r.summary()
    assert r.exit_code == 0, r.summary()
    assert r.executed >= 1, r.summary()
    assert r.failures == r.errors == r.skipped == 0, r.summary()
