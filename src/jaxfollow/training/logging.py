"""Run logging: TensorBoard (tensorboardX), a metrics CSV, a tqdm progress bar.

``OUT/metrics.csv`` is long-format, one row per value::

    step,wall_time,split,metric,value
    50,12.3,train,loss,0.41
    50,12.3,train,samples_per_s,812.0
    1000,80.1,val,loss,0.38

so metrics of any model and validation rows at other steps share one file.
On resume from step ``s`` rows after ``s`` (written by the interrupted run
after its last checkpoint) are dropped, and TensorBoard purges events after
``s``, so the logs read like one uninterrupted run.
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import Mapping

import tqdm

CSV_NAME = "metrics.csv"
TB_DIR = "tb"
FIELDS = ("step", "wall_time", "split", "metric", "value")


def _truncate_csv(path: Path, after_step: int) -> None:
    if not path.exists():
        return
    with path.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if r.get("step", "").isdigit() and int(r["step"]) <= after_step]
    tmp = path.with_name(path.name + ".tmp")
    with tmp.open("w", newline="") as f:
        w = csv.DictWriter(f, FIELDS)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def read_metrics_csv(path: str | Path) -> list[dict]:
    """Rows of a metrics CSV with ``step`` as int and ``value`` as float."""
    with Path(path).open(newline="") as f:
        return [
            {**r, "step": int(r["step"]), "value": float(r["value"]), "wall_time": float(r["wall_time"])}
            for r in csv.DictReader(f)
        ]


class RunLogger:
    """Writes metrics to TensorBoard and CSV and drives the progress bar.

    Args:
      out_dir: run directory (``tb/`` and ``metrics.csv`` go there).
      start_step: first step of this (possibly resumed) run.
      total_steps: last step, for the progress bar.
      progress: show the tqdm bar.
    """

    def __init__(self, out_dir: str | Path, start_step: int, total_steps: int, progress: bool = True):
        from tensorboardX import SummaryWriter

        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.csv_path = self.out_dir / CSV_NAME
        _truncate_csv(self.csv_path, start_step)
        new = not self.csv_path.exists()
        self._csv_file = self.csv_path.open("a", newline="")
        self._csv = csv.DictWriter(self._csv_file, FIELDS)
        if new:
            self._csv.writeheader()
        self.tb = SummaryWriter(str(self.out_dir / TB_DIR), purge_step=start_step if start_step > 0 else None)
        self._t0 = time.time()
        self.bar = tqdm.tqdm(total=total_steps, initial=start_step, disable=not progress, unit="step", dynamic_ncols=True)

    def log(self, step: int, split: str, values: Mapping[str, float]) -> None:
        """Write scalar ``values`` under ``split/`` at ``step``."""
        t = round(time.time() - self._t0, 3)
        for name, v in values.items():
            v = float(v)
            self._csv.writerow({"step": int(step), "wall_time": t, "split": split, "metric": name, "value": v})
            self.tb.add_scalar(f"{split}/{name}", v, int(step))
        self._csv_file.flush()

    def progress(self, n_steps: int, **postfix: float) -> None:
        """Advance the bar by ``n_steps`` and show ``postfix`` (e.g. loss, samples/s)."""
        self.bar.update(n_steps)
        if postfix:
            self.bar.set_postfix({k: (f"{v:.4g}" if isinstance(v, float) else v) for k, v in postfix.items()}, refresh=False)

    def message(self, text: str) -> None:
        """Print a line without breaking the bar."""
        self.bar.write(text)

    def close(self) -> None:
        self.bar.close()
        self.tb.flush()
        self.tb.close()
        self._csv_file.close()
