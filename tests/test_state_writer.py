"""Replay-protection state written from a thread (``links.state_writer``), as the radio does.

Real files in a temporary folder, real threads; the frames are the signing tests' hand-signed
coordination frames.
"""

from __future__ import annotations

import json
from pathlib import Path

from test_signing import KEY, _clock, _now_ts, _sign, _unsigned

from medusa_onboard.links.signing import FrameVerifier, Verdict
from medusa_onboard.links.state_writer import BackgroundWriter


def test_a_background_verifier_leaves_the_same_state_file_as_a_synchronous_one(
    tmp_path: Path,
) -> None:
    frames = [_sign(_unsigned(sysid=s), KEY, _now_ts() + k) for k in range(30) for s in (2, 3)]
    files = {}
    for mode in (False, True):
        path = tmp_path / f"{mode}.rx-signing.json"
        v = FrameVerifier(KEY, path, clock=_clock, background=mode)
        assert [v.check(f) for f in frames] == [Verdict.OK] * len(frames)
        assert v.close()
        files[mode] = path.read_text()
    assert files[True] == files[False]
    assert json.loads(files[True]) == {"streams": [[0, 2, 1, _now_ts() + 29],
                                                   [0, 3, 1, _now_ts() + 29]]}
    again = FrameVerifier(KEY, tmp_path / "True.rx-signing.json", clock=_clock)  # restarted
    assert again.check(frames[-1]) is Verdict.REPLAY
    assert not list(tmp_path.glob(".*tmp"))


def test_a_failed_background_write_is_counted_and_the_frame_still_accepted(
    tmp_path: Path,
) -> None:
    v = FrameVerifier(KEY, tmp_path / "missing" / "rx.json", clock=_clock, background=True)
    assert v.check(_sign(_unsigned(), KEY, _now_ts())) is Verdict.OK
    assert v.close()
    assert v.save_errors == 1 and v.stats.ok == 1


def test_the_file_holds_the_newest_text_given(tmp_path: Path) -> None:
    path = tmp_path / "state.json"
    errors: list[OSError] = []
    w = BackgroundWriter(path, on_error=errors.append)
    for k in range(200):
        w.submit(f"{k}\n")
    assert w.flush(timeout=30.0)
    assert path.read_text() == "199\n" and errors == []
    w.submit("last\n")
    assert w.close(timeout=30.0)
    assert path.read_text() == "last\n"
