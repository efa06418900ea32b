"""A campaign directory: the SPEC it runs, result parts written as runs arrive, the merged table.

Layout of DIR::

    spec.toml          the SPEC's text (--resume needs the same)
    meta.json          where the SPEC was (mission files are resolved there) and its SHA-256
    parts/*.parquet    one file per finished batch, written to a temporary name then renamed
    runs.parquet       every row, merged from the parts (sorted by arm order, then sample)

A part is complete or absent (atomic rename), so Ctrl-C or a killed driver or worker loses only
the batches in flight; ``--resume`` flies the (arm, sample) pairs no part holds.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from campaign.runner import METRICS, OPERATION
from campaign.spec import CampaignSpec
from depthpilot.config import ConfigError

SPEC_NAME = "spec.toml"
META_NAME = "meta.json"
"""Where the SPEC came from (a mission file is resolved there on replay)."""
PARTS = "parts"
RUNS = "runs.parquet"


def schema(factor_names: Sequence[str]) -> pa.Schema:
    """Column types of a result row."""
    fields = [pa.field("run_id", pa.string()), pa.field("arm", pa.string()), pa.field("sample", pa.int64()),
              pa.field("seed", pa.int64()), pa.field("sensor_seed", pa.int64())]
    fields += [pa.field(name, pa.float64()) for name in factor_names]
    fields += [pa.field(name, pa.float64()) for name in METRICS]
    fields += [pa.field(name, pa.float64()) for name in OPERATION]
    fields += [pa.field("status", pa.string()), pa.field("reason", pa.string()),
               pa.field("wall_s", pa.float64())]
    return pa.schema(fields)


class CampaignStore:
    """Reads and writes one campaign directory."""

    def __init__(self, out_dir: Path, spec: CampaignSpec) -> None:
        self.dir = out_dir
        self.spec = spec
        self.schema = schema([f.name for f in spec.factors])
        self._count = 0
        self.damaged: list[tuple[Path, str]] = []
        """Parts the last :meth:`read_parts` skipped, with why."""

    def check(self, *, resume: bool) -> None:
        """Refuse (ConfigError) what :meth:`open` would refuse, writing nothing."""
        self._validate(resume=resume)

    def open(self, *, resume: bool) -> None:
        """Create DIR for a new campaign, or check it holds this SPEC when resuming."""
        self._validate(resume=resume)
        spec_file = self.dir / SPEC_NAME
        (self.dir / PARTS).mkdir(parents=True, exist_ok=True)
        if not spec_file.exists():
            tmp = spec_file.with_suffix(".tmp")
            tmp.write_text(self.spec.text)
            os.replace(tmp, spec_file)
            (self.dir / META_NAME).write_text(json.dumps({"spec_dir": str(self.spec.base_dir),
                                                          "fingerprint": self.spec.fingerprint}) + "\n")

    def _validate(self, *, resume: bool) -> None:
        spec_file = self.dir / SPEC_NAME
        if spec_file.exists():
            if not resume:
                raise ConfigError(f"{self.dir} already holds a campaign: --resume to continue it, "
                                  "or choose another --out")
            if spec_file.read_text() != self.spec.text:
                raise ConfigError(f"{self.dir}: its {SPEC_NAME} differs from this SPEC; --resume needs the "
                                  "same SPEC (start a new --out for a changed one)")
            meta = self.dir / META_NAME
            try:
                stored = json.loads(meta.read_text()).get("fingerprint") if meta.is_file() else None
            except (OSError, ValueError, AttributeError):
                raise ConfigError(f"{meta}: unreadable; --resume cannot check the mission file") from None
            if stored is not None and stored != self.spec.fingerprint:
                raise ConfigError(f"{self.dir}: the mission file {self.spec.settings.mission} changed since "
                                  "the campaign started; --resume needs the same (start a new --out)")
        elif self.dir.exists() and (not self.dir.is_dir() or any(self.dir.iterdir())):
            raise ConfigError(f"{self.dir} exists and is not a campaign directory")

    def write_part(self, rows: Sequence[Mapping[str, Any]]) -> Path:
        """Store finished rows as one part (atomic)."""
        self._count += 1
        name = f"part-{time.time_ns():020d}-{os.getpid()}-{self._count:06d}.parquet"
        path = self.dir / PARTS / name
        tmp = path.with_suffix(".tmp")
        table = pa.Table.from_pylist(list(rows), schema=self.schema)
        pq.write_table(table, tmp)
        os.replace(tmp, path)
        return path

    def _read_part(self, path: Path) -> pa.Table | None:
        """A part's rows, or None (and the path in :attr:`damaged`) if it is not a whole part of
        this campaign: unreadable, another schema, or rows without identity."""
        try:
            table = pq.read_table(path)
            if table.schema.remove_metadata() != self.schema:
                raise ValueError("columns differ from this campaign's")
            for key in ("run_id", "arm", "sample", "seed", "sensor_seed", "status"):
                if table[key].null_count:
                    raise ValueError(f"null {key}")
            return table
        except (OSError, ValueError, pa.ArrowException) as exc:
            self.damaged.append((path, str(exc).splitlines()[0][:120]))
            return None

    def set_aside_damaged(self) -> list[tuple[Path, str]]:
        """Rename the damaged parts found by the last read to ``*.damaged`` (their runs are then
        missing, and flown again by --resume); return them with the reason."""
        out = []
        for path, why in self.damaged:
            if path.exists():
                os.replace(path, path.with_name(path.name + ".damaged"))
                out.append((path, why))
        self.damaged = []
        return out

    def read_parts(self) -> pa.Table:
        """Every stored row of the whole parts (duplicates of an (arm, sample) kept once); parts
        that are not whole are skipped and listed in :attr:`damaged`."""
        self.damaged = []
        files = sorted((self.dir / PARTS).glob("part-*.parquet"))
        tables = [t for t in (self._read_part(f) for f in files) if t is not None]
        if not tables:
            return self.schema.empty_table()
        table = pa.concat_tables(tables)
        keys = [f"{a}\0{s}" for a, s in zip(table["arm"].to_pylist(), table["sample"].to_pylist(), strict=True)]
        _, first = np.unique(np.array(keys, dtype=object), return_index=True)
        return table.take(pa.array(np.sort(first)))

    def done(self) -> set[tuple[str, int]]:
        """(arm, sample) pairs already stored."""
        table = self.read_parts()
        return set(zip(table["arm"].to_pylist(), table["sample"].to_pylist(), strict=True))

    def merge(self) -> pa.Table:
        """Write ``runs.parquet`` from the parts, sorted by arm (SPEC order) then sample; return it."""
        table = self.read_parts()
        order = {a.name: i for i, a in enumerate(self.spec.arms)}
        arm_rank = np.array([order.get(a, len(order)) for a in table["arm"].to_pylist()], dtype=np.int64)
        idx = np.lexsort((table["sample"].to_numpy(), arm_rank))
        table = table.take(pa.array(idx))
        tmp = self.dir / (RUNS + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, self.dir / RUNS)
        return table


def columns(table: pa.Table) -> dict[str, np.ndarray]:
    """A table as numpy columns (strings as object arrays)."""
    out: dict[str, np.ndarray] = {}
    for name in table.column_names:
        col = table[name]
        out[name] = (np.array(col.to_pylist(), dtype=object) if pa.types.is_string(col.type)
                     else col.to_numpy(zero_copy_only=False))
    return out

