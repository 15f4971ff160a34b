"""``fivesix warm-up`` / :func:`warm_up_all` reaches every numba kernel the graph runs: after
it, detection, fusion and both trackers on rendered frames compile nothing new (a kernel
compiled on the first real frame is a 10 s hole in a node's output)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
from numba.core.registry import CPUDispatcher


def _signatures() -> dict[str, set[str]]:
    out: dict[str, set[str]] = {}
    for name, mod in list(sys.modules.items()):
        if name.startswith("fivesix_tracking"):
            for k, v in list(vars(mod).items()):
                if isinstance(v, CPUDispatcher):
                    out[f"{name}.{k}"] = {str(s) for s in v.signatures}
    return out


def test_warm_up_covers_what_real_frames_compile():
    from fivesix_tracking.evaluation import detect_sequence
    from fivesix_tracking.synth.dataset import sequence
    from fivesix_tracking.tracker.profiles import build_tracker, make_config
    from fivesix_tracking.warm_up import _readonly, _shipped_body, warm_up_all
    from fivesix_tracking.shipped import shipped_file

    warm_up_all(log=lambda _line: None)
    before = _signatures()
    data = detect_sequence(sequence(1, 5, fps=5.0, n_frames=4))
    body = _shipped_body(shipped_file("config/workcell.yaml"))
    for profile in ("seed", "default"):
        tracker = build_tracker(body, make_config(profile))
        for k, cloud in enumerate(data.clouds):
            tracker.step(_readonly(np.asarray(cloud, np.float32)), k)
    after = _signatures()
    new = {k: sorted(v - before.get(k, set())) for k, v in after.items() if v - before.get(k, set())}
    assert not new, f"compiled on real frames, not by the warm-up: {new}"


def test_cli_warm_up_reports_its_parts():
    proc = subprocess.run([sys.executable, "-m", "fivesix_tracking.cli", "warm-up", "--json"], capture_output=True,
                          text=True, timeout=900, stdin=subprocess.DEVNULL)
    assert proc.returncode == 0, proc.stderr
    import json

    out = json.loads(proc.stdout)
    assert set(out["parts_s"]) == {"synthetic workcell", "segmentation", "fusion", "tracker (seed)", "tracker (default)"}


def test_cli_warm_up_bad_params_file_is_one_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "fivesix_tracking.cli", "warm-up", "--params-file",
                           str(tmp_path / "none.yaml")], capture_output=True, text=True, timeout=300,
                          stdin=subprocess.DEVNULL)
    assert proc.returncode == 2 and proc.stderr.strip().startswith("fivesix warm-up: "), proc.stderr
    assert "Traceback" not in proc.stderr
