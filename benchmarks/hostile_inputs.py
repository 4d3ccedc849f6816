"""Cost of refusing hostile input files: an alias bomb (world, tracker config, ROS camera_info), a 50 MB world, and
a world of obstacles just under the 256 KiB size limit (the most a file can cost before a limit refuses it).

Each file is written to a scratch folder and loaded in this process (imports done before the clock starts); the time
to the error and the length of its message are printed, with the figures as JSON on the last line.

    .venv/bin/python benchmarks/hostile_inputs.py
"""

from __future__ import annotations

import json
import tempfile
import time
from pathlib import Path

from eventbot.errors import EventbotError
from perception.camera import load_camera
from sim.world_spec import load_world_spec
from tracker.config import build_config


def alias_bomb(levels: int = 9) -> str:
    """The "billion laughs" shape, ~1 KB: each level a list of 9 aliases of the one before (9**levels values)."""
    text = "l0: &l0 [" + ", ".join(['"lol lol lol lol lol lol lol lol lol lol"'] * 9) + "]\n"
    for i in range(1, levels + 1):
        text += f"level_{i:02d}: &l{i} [{', '.join([f'*l{i - 1}'] * 9)}]\n"
    return text + "robot: {start: [0, 0]}\n"


def refuse(loader, path: Path) -> dict:
    t0 = time.perf_counter()
    try:
        loader(path)
        message = ""
    except EventbotError as exc:
        message = str(exc)
    return {"file": path.name, "bytes": path.stat().st_size, "seconds": round(time.perf_counter() - t0, 4),
            "message_chars": len(message), "refused": bool(message), "message": message[:160]}  # fmt: skip


def loader_speed(text: str) -> dict:
    """Seconds to parse ``text`` with the project's loader, plain ``yaml.CSafeLoader`` and pure-Python
    ``yaml.SafeLoader`` (best of 2, interleaved), and the ratios."""
    import yaml

    from eventbot.yaml_loading import parse_yaml

    best = {"project_s": 1e9, "csafe_s": 1e9, "safe_s": 1e9}
    for _ in range(2):
        for key, fn in [
            ("project_s", lambda: parse_yaml(text)),
            ("csafe_s", lambda: yaml.load(text, Loader=yaml.CSafeLoader)),
            ("safe_s", lambda: yaml.load(text, Loader=yaml.SafeLoader)),
        ]:
            t0 = time.perf_counter()
            fn()
            best[key] = min(best[key], time.perf_counter() - t0)
    best = {k: round(v, 3) for k, v in best.items()}
    best["project_vs_csafe"] = round(best["project_s"] / best["csafe_s"], 3)
    best["safe_vs_project"] = round(best["safe_s"] / best["project_s"], 2)
    return best


def main() -> int:
    rows = []
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        for name, loader in [
            ("world_bomb.yaml", load_world_spec),
            ("tracker_bomb.yaml", lambda p: build_config(None, p)),
            ("camera_bomb.yaml", load_camera),
        ]:
            (root / name).write_text(alias_bomb())
            rows.append(refuse(loader, root / name))
        big = root / "world_50MB.yaml"
        line = b"  - {shape: box, pose: [1.5, 2.5], size: [0.3, 0.3, 0.5]}\n"
        with open(big, "wb") as f:
            f.write(b"name: big\nrobot: {start: [0, 0]}\nobstacles:\n" + line * (50_000_000 // len(line)))
        rows.append(refuse(load_world_spec, big))
        under = root / "world_250KB.yaml"
        with open(under, "wb") as f:
            f.write(b"name: big\nrobot: {start: [0, 0]}\nobstacles:\n" + line * (250_000 // len(line)))
        rows.append(refuse(load_world_spec, under))
        speed = loader_speed(under.read_text())
    for r in rows:
        print(
            f"{r['file']:18} {r['bytes']:>11,} B  {r['seconds']:.4f} s  {r['message_chars']:4d} chars  {r['message']}"
        )
    print(
        f"parsing the 250 KB world: project loader {speed['project_s']:.2f} s, yaml.CSafeLoader "
        f"{speed['csafe_s']:.2f} s ({speed['project_vs_csafe']:.2f}x), pure-Python yaml.SafeLoader "
        f"{speed['safe_s']:.2f} s ({speed['safe_vs_project']:.1f}x the project loader)"
    )
    print(json.dumps({"data": "generated hostile files", "rows": rows, "loader_speed": speed}))
    return 0 if all(r["refused"] for r in rows[:4]) else 1


if __name__ == "__main__":
    raise SystemExit(main())
