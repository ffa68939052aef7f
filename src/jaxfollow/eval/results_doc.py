"""``docs/results.md``: a run's report under a header naming the run's date and commit."""

from __future__ import annotations

from pathlib import Path


def git_commit(where: Path, short: bool = True) -> str | None:
    """The commit of the git checkout holding ``where`` (``git rev-parse [--short] HEAD``); ``None`` outside one."""
    import subprocess

    try:
        out = subprocess.run(["git", "rev-parse", *(["--short"] if short else []), "HEAD"], cwd=where,
                             capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    commit = out.stdout.strip() if out.returncode == 0 else ""
    return commit or None


def write_results(report: Path, path: Path, commit: str | None = None, date: str | None = None) -> Path:
    """Write ``report`` (a run's ``report.md``) as ``path`` under a header naming the run's date and commit.

    Figures stay with the run: an image line becomes its path under the run folder.

    Raises:
      ValueError: ``report`` does not exist (run the report stage first).
    """
    import datetime
    import re

    report = Path(report)
    if not report.is_file():
        raise ValueError(f"{report} does not exist: run the report stage first (--stage report)")
    commit = commit or git_commit(Path.cwd()) or "unknown"
    date = date or datetime.date.today().isoformat()
    try:
        run_dir = report.parent.resolve().relative_to(Path.cwd().resolve())
    except ValueError:
        run_dir = report.parent
    body = re.sub(r"^!\[([^\]]*)\]\(([^)]+)\)$", lambda m: f"(figure: `{run_dir}/{m.group(2)}`)",
                  report.read_text(), flags=re.M)
    head = ["# Results", "",
            "The main job's report (`runs/demo/report.md`), copied from one run by "
            "`python -m jaxfollow.demo --results docs/results.md`: every table below is written by the report "
            "code from that run's `results/*.json`.", "",
            f"- Date of the run: {date}", f"- Commit of the run: {commit}", "",
            "How each option was chosen, and the measurements behind the settings, are in `docs/experiments.md`.",
            "", "---", ""]
    body = re.sub(r"^# jaxfollow demo report\n", "", body)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(head) + body)
    return path
