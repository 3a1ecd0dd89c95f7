"""A sweep's folder: its definition, the rows as they arrive, and the final table.

    DIR/sweep.json          what the sweep is (system, inputs, design, metrics, ...)
    DIR/parts/*.parquet     rows, written as batches finish (each file complete or absent)
    DIR/sweep.parquet, .csv the table: every row so far, in run order

A part is written to a temporary name and renamed, so a killed process leaves whole parts
only; ``resume`` reads them and runs the design points that have no row.
"""
from __future__ import annotations

import glob
import json
import os
import uuid

from ..errors import GearlibError


class Store:
    """The files of one sweep in ``folder``."""

    def __init__(self, folder):
        self.folder = os.path.abspath(folder)
        self.parts = os.path.join(self.folder, "parts")
        self.definition_path = os.path.join(self.folder, "sweep.json")

    def open(self, definition, resume):
        """Start (or, with ``resume``, continue) the sweep ``definition`` (a JSON-able dict);
        returns the runs that already have a row."""
        if os.path.exists(self.definition_path):
            if not resume:
                raise GearlibError(f"{self.folder} already holds a sweep; give --resume to "
                                   f"continue it, or choose another --out folder")
            with open(self.definition_path) as fh:
                before = json.load(fh)
            differs = sorted(k for k in set(before) | set(definition)
                             if before.get(k) != definition.get(k))
            if differs:
                raise GearlibError(f"--resume: {self.folder} holds another sweep (it differs in "
                                   f"{', '.join(differs)}); give the same inputs, design, seed "
                                   f"and metrics, or choose another --out folder")
            return set(int(r) for r in self.table()["run"]) if self._part_files() else set()
        os.makedirs(self.parts, exist_ok=True)
        _atomic_write(self.definition_path, json.dumps(definition, indent=1) + "\n")
        return set()

    def add(self, rows):
        """Keep ``rows`` (dicts) as one part."""
        if not rows:
            return
        import pandas as pd
        path = os.path.join(self.parts, f"part-{min(r['run'] for r in rows):08d}-"
                                        f"{uuid.uuid4().hex[:8]}.parquet")
        tmp = path + ".tmp"
        pd.DataFrame(rows).to_parquet(tmp, index=False)
        os.replace(tmp, path)

    def _part_files(self):
        return sorted(glob.glob(os.path.join(self.parts, "*.parquet")))

    def table(self, columns=None):
        """Every row kept so far, in run order (a run kept twice counts once)."""
        import pandas as pd
        files = self._part_files()
        if not files:
            return pd.DataFrame(columns=columns or ["run"])
        df = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
        df = df.drop_duplicates("run").sort_values("run", kind="stable").reset_index(drop=True)
        return df[columns] if columns else df

    def finish(self, table):
        """Write ``DIR/sweep.parquet`` and ``DIR/sweep.csv``; returns their paths."""
        paths = {"parquet": os.path.join(self.folder, "sweep.parquet"),
                 "csv": os.path.join(self.folder, "sweep.csv")}
        tmp = paths["parquet"] + ".tmp"
        table.to_parquet(tmp, index=False)
        os.replace(tmp, paths["parquet"])
        tmp = paths["csv"] + ".tmp"
        table.to_csv(tmp, index=False)
        os.replace(tmp, paths["csv"])
        return paths


def _atomic_write(path, text):
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)
