"""The one progress display of the commands: a tqdm bar on stderr.

The library never prints. A long library call takes ``progress(done, total, note)``
(``harness.workers.Progress``) and the sweep runner ``on_plan`` / ``on_done``; a ``Bar``
is all three, and prints messages (a failed point) above itself.
"""

from __future__ import annotations

import sys
from typing import Any


class Bar:
    """A bar over ``total`` steps, made on the first report; silent when not ``enabled``
    (messages still go to stderr). ``heading``: what the sweep plan's line starts with."""

    def __init__(self, enabled: bool = True, *, desc: str | None = None, unit: str = "it", leave: bool = True,
                 heading: str = ""):
        self.enabled, self.desc, self.unit, self.leave, self.heading = enabled, desc, unit, leave, heading
        self.bar: Any = None

    def __call__(self, done: int, total: int, note: str = "") -> None:
        """A library's report: ``done`` of ``total`` steps, with an optional note."""
        if not self.enabled:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=self.desc, unit=self.unit, leave=self.leave, dynamic_ncols=True,
                            file=sys.stderr)
        if done < self.bar.n or total != self.bar.total:  # the next phase of the call
            self.bar.reset(total)
        if note:
            self.bar.set_postfix_str(note, refresh=False)
        self.bar.update(done - self.bar.n)

    def plan(self, n_cached: int, n_todo: int) -> None:
        """The sweep runner's plan: points from the cache and points to compute."""
        print(f"{self.heading}{n_cached} point(s) from cache, {n_todo} to compute", file=sys.stderr)
        self.todo, self.finished = n_todo, 0
        if n_todo:
            self(0, n_todo)

    def done(self, rec) -> None:
        """One point computed (a failure is printed with its parameters)."""
        if not rec.ok:
            self.write(f"FAILED {rec.point.describe()}: {rec.outcome.get('error')}")
        self.finished += 1
        self(self.finished, self.todo)

    def write(self, message: str) -> None:
        if self.bar is not None:
            self.bar.write(message, file=sys.stderr)
        else:
            print(message, file=sys.stderr)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self) -> Bar:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
