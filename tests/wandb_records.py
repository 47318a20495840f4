"""Read an offline wandb run file (run-<id>.wandb): the history steps it logged.

The file is wandb's 7-byte header (":W&B", magic, version) then a LevelDB-style log of
protobuf `Record`s in 32 KiB blocks (chunk header: crc32, length, type FULL/FIRST/MIDDLE/LAST).
"""

from __future__ import annotations

from pathlib import Path

BLOCK = 32768
HEADER = 7


def records(path: str | Path):
    from wandb.proto import wandb_internal_pb2 as pb

    data = Path(path).read_bytes()
    assert data[:4] == b":W&B", f"{path} is not a wandb run file"
    pos, buf = HEADER, b""
    while pos + HEADER <= len(data):
        left = BLOCK - pos % BLOCK
        if left < HEADER:  # block padding
            pos += left
            continue
        length = int.from_bytes(data[pos + 4 : pos + 6], "little")
        kind = data[pos + 6]
        if pos + HEADER + length > len(data):
            return  # a record still being written by wandb's core process
        buf += data[pos + HEADER : pos + HEADER + length]
        pos += HEADER + length
        if kind in (1, 4):  # FULL, LAST
            record = pb.Record()
            record.ParseFromString(buf)
            yield record
            buf = b""


def history(path: str | Path) -> list[tuple[int, set[str]]]:
    """(step, logged keys) of every history row, in file order."""
    rows = []
    for r in records(path):
        if r.WhichOneof("record_type") == "history":
            keys = {item.key or "/".join(item.nested_key) for item in r.history.item}
            rows.append((int(r.history.step.num), keys))
    return rows


def offline_runs(folder: str | Path) -> list[Path]:
    """The run-<id>.wandb files under `folder`, oldest first."""
    return sorted(Path(folder).rglob("offline-run-*/run-*.wandb"), key=lambda p: p.parent.name)


def wait_for_step(folder: str | Path, step: int, timeout: float = 60.0) -> None:
    """wandb's core process may still be flushing an offline run after finish(): wait for `step`."""
    import time

    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if any(s == step for f in offline_runs(folder) for s, _ in history(f)):
            return
        time.sleep(0.5)


def run_info(path: str | Path) -> dict:
    """The run record of an offline run file: id, group, job_type and display name."""
    for r in records(path):
        if r.WhichOneof("record_type") == "run":
            return {
                "id": r.run.run_id,
                "group": r.run.run_group,
                "job_type": r.run.job_type,
                "name": r.run.display_name,
            }
    raise AssertionError(f"{path} has no run record")


def history_values(path: str | Path) -> list[tuple[int, dict]]:
    """(step, {key: value_json}) of every history row, in file order."""
    rows = []
    for r in records(path):
        if r.WhichOneof("record_type") == "history":
            rows.append(
                (
                    int(r.history.step.num),
                    {item.key or "/".join(item.nested_key): item.value_json for item in r.history.item},
                )
            )
    return rows
