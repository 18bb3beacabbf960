"""A campaign directory: campaign.json, append-only chunk files (written atomically), resume."""

from __future__ import annotations

import json
import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from ..exceptions import CampaignError, ScenarioError
from .chunks import RUN_FIELDS


def _chunk_path(out: Path, index: int) -> Path:
    return out / "chunks" / f"chunk-{index:05d}.npz"


def _write_chunk(out: Path, index: int, result: dict[str, np.ndarray]) -> None:
    """Write atomically: a half-written chunk never looks finished to ``resume``."""
    path = _chunk_path(out, index)
    staging = path.with_name(f".{path.stem}.{os.getpid()}.tmp.npz")
    np.savez(staging, **result)
    os.replace(staging, path)


def _read_chunk(path: Path) -> dict[str, np.ndarray] | None:
    """A finished chunk's arrays, or None when it is missing or unreadable (run it again)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            arrays = {name: data[name] for name in data.files}
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError):
        return None
    if not {"runs", "wall_time", *RUN_FIELDS} <= set(arrays):
        return None  # an older or foreign file: not one of ours
    return arrays


def _prepare(out: Path, definition: dict[str, Any], resume: bool) -> None:
    """Create ``out`` with campaign.json, or check it holds this campaign when resuming."""
    record = out / "campaign.json"
    if resume and not out.is_dir():
        raise CampaignError(f"--resume: {out} does not exist, so there is no campaign to complete")
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"{out}: exists and is not a folder")
    if out.exists() and any(out.iterdir()):
        if not resume:
            raise ScenarioError(
                f"{out}: already exists; sfsmc never overwrites a campaign (choose --out, or "
                "--resume to complete it)"
            )
        if not record.is_file():
            raise CampaignError(f"{out}: has no campaign.json, so it is no campaign to resume")
        try:
            stored = json.loads(record.read_text(encoding="utf-8"))
        except (UnicodeDecodeError, json.JSONDecodeError) as error:
            raise CampaignError(f"{record}: is not a campaign record (not JSON: {error})") from None
        if not isinstance(stored, dict):
            raise CampaignError(f"{record}: is not a campaign record (not a JSON object)")
        difference = _first_difference(stored, json.loads(json.dumps(definition)))
        if difference is not None:
            key, there, now = difference
            what = _IDENTITY_MEANING.get(key, "")
            raise CampaignError(
                f"{out}: cannot resume: {key} differs from the campaign stored there "
                f"({_short(there)} there, {_short(now)} now){what}"
            )
    (out / "chunks").mkdir(parents=True, exist_ok=True)
    if not record.is_file():
        staging = record.with_name(".campaign.json.tmp")
        staging.write_text(json.dumps(definition, indent=2))
        os.replace(staging, record)


#: What a differing identity key means, said after it when --resume is refused.
_IDENTITY_MEANING = {
    "identity": ": the campaign predates the identity record; start a new one",
    "identity.plan_sha256": ": the resolved case (scenario, robot options, settings) changed",
    "identity.robot_files_sha256.urdf": ": the robot's URDF changed since the campaign began",
    "identity.robot_files_sha256.srdf": ": the robot's SRDF changed since the campaign began",
    "identity.robot_files_sha256.nominal_urdf": ": the nominal URDF changed since it began",
    "identity.sfsmc": ": another sfsmc version started it",
}


def _first_difference(stored: Any, wanted: Any, path: str = "") -> tuple[str, Any, Any] | None:
    """The first (dotted key, stored, wanted) that differs between two JSON values."""
    if isinstance(stored, dict) and isinstance(wanted, dict):
        for key in wanted:
            if key not in stored:
                return (f"{path}{key}", None, wanted[key])
            found = _first_difference(stored[key], wanted[key], f"{path}{key}.")
            if found is not None:
                return found
        return None
    return None if stored == wanted else (path.rstrip(".") or "the record", stored, wanted)


def _short(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _assemble(out, chunks, q0, v0, factors, references=None) -> dict[str, np.ndarray]:
    """Every run's indices, in run order, from the chunk files."""
    parts = []
    for chunk in chunks:
        result = _read_chunk(_chunk_path(out, chunk.index))
        if result is None:
            raise CampaignError(f"{out}: chunk {chunk.index} is missing after the campaign ran")
        parts.append(result)
    runs = {name: np.concatenate([p[name] for p in parts]) for name in ("runs", *RUN_FIELDS)}
    order = np.argsort(runs["runs"], kind="stable")
    runs = {k: v[order] for k, v in runs.items()}
    count = len(q0)
    draw = runs["runs"] // count
    runs.update(
        q0=q0[runs["runs"] % count],
        v0=v0[runs["runs"] % count],
        draw=draw,
        mass_factor=factors[draw],
        chunk_wall_time=np.array([float(p["wall_time"]) for p in parts]),
    )
    if references is not None:  # each run's own quintic: where it starts and ends
        runs.update(
            q_d0=references[0][runs["runs"] % count], q_d_goal=references[1][runs["runs"] % count]
        )
    return runs
