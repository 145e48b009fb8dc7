"""The common ground of the OpenSim tool wrappers (no OpenSim needed here)."""

from __future__ import annotations


def test_console_output_of_native_code_goes_to_the_log_not_the_terminal(tmp_path, capfd):
    """What C++ prints (simulated by writing to the file descriptors) lands in the log; the
    terminal is restored afterwards."""
    import os

    from kneetribo.msk.opensim_tools import console_to

    print("before", flush=True)
    with console_to(tmp_path / "opensim.log"):
        os.write(1, b"MODEL: subject\n")
        os.write(2, b"[warning] Couldn't find file 'r_pelvis.vtp'\n")
    print("after", flush=True)
    out, err = capfd.readouterr()
    assert out == "before\nafter\n" and err == ""
    assert (tmp_path / "opensim.log").read_text() == (
        "MODEL: subject\n[warning] Couldn't find file 'r_pelvis.vtp'\n")
