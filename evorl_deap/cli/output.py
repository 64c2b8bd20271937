"""What the command prints about a run: its summary line, its roll-outs, error lines, and a
grid's progress bar.

Text read from a run folder may come from someone else's machine, so it passes through
:func:`printable` before it reaches the terminal.
"""

from __future__ import annotations

import sys
import threading

from evorl_deap.cli.options import PROG

__all__ = ["GridBar", "print_error", "print_rollout", "print_summary", "printable",
           "solved_text"]


def printable(text: str) -> str:
    """``text`` without control characters (a shared file must not drive the terminal)."""
    return "".join(c if c.isprintable() or c in "\n\t" else "?" for c in text)


def print_summary(summary: dict) -> None:
    """The run's final best, whether it solved the env, its cost, and its best instinct."""
    name = printable(str(summary["name"]))
    print(f"{name}: final best {summary['final_best']:.2f} ({solved_text(summary)}), "
          f"{summary['episodes']:,} training episodes, {summary['generations']} generations, "
          f"population instinct ratio {summary['final_instinct_ratio'] or 0.0:.2f}")
    if summary.get("best_tree"):
        print(f"best instinct: {printable(str(summary['best_tree']))}")


def solved_text(summary: dict) -> str:
    """``solved at N episodes``, ``not solved``, or, for a run whose best reached the
    threshold and then fell below it, ``not solved: reached T at N episodes, then fell below``."""
    at = summary.get("solved_at")
    if summary["solved"]:
        return f"solved at {at:,} episodes" if isinstance(at, int) else "solved"
    if isinstance(at, int):
        threshold = summary.get("reward_threshold")
        reached = f"reached {threshold:g}" if isinstance(threshold, (int, float)) else \
            "reached the threshold"
        return f"not solved: {reached} at {at:,} episodes, then fell below"
    return "not solved"


def print_rollout(result: dict) -> None:
    """A roll-out's returns and instinct ratio (:meth:`~evorl_deap.experiments.Policy.rollout`)."""
    returns = ", ".join(f"{r:.1f}" for r in result["returns"])
    print(f"roll-out returns: {returns} (instinct ratio {result['instinct_ratio']:.2f})")


def print_error(exc: BaseException) -> None:
    """``evorl-deap: error: <one line>`` on stderr; an ``OSError`` names its file."""
    if isinstance(exc, OSError) and exc.filename is not None:
        text = f"{exc.filename}: {exc.strerror or exc}"
    else:
        text = str(exc)
    print(f"{PROG}: error: {printable(' '.join(text.split()))}", file=sys.stderr)


class GridBar:
    """A bar over a grid's runs that also shows the runs in progress in this process and their
    training episodes, and redraws itself every ``redraw_seconds`` so that its clock moves
    while a long run or lockstep group trains (a grid of one 60-run group may finish its first
    run after an hour). Use it as a context manager.

    :param budgets: the training budget of every run of the grid, by name.
    :param enabled: ``False`` draws nothing and prints nothing (``--quiet``).
    :param redraw_seconds: seconds between redraws while nothing else moves the bar.
    """

    def __init__(self, budgets: dict[str, int], enabled: bool = True,
                 redraw_seconds: float = 5.0) -> None:
        self.budgets = budgets
        self.redraw_seconds = redraw_seconds
        self.running: dict[str, int] = {}
        self.bar = None
        self._lock = threading.Lock()  # running is written here and read by the redraws
        self._stop = threading.Event()
        self._ticker = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=len(budgets), unit="run", file=sys.stderr, dynamic_ncols=True)

    def __enter__(self) -> GridBar:
        if self.bar is not None:
            self._ticker = threading.Thread(target=self._redraw, name="grid-bar", daemon=True)
            self._ticker.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        if self._ticker is not None:
            self._ticker.join()
        if self.bar is not None:
            self.bar.close()

    def done(self, name: str, status: str) -> None:
        """A run ended (``run_grid``'s ``on_done``): a line, and one more on the bar."""
        with self._lock:
            self.running.pop(name, None)
        if self.bar is not None:
            self.bar.write(f"{name}: {status}", file=sys.stdout)
            self._postfix()
            self.bar.update(1)

    def progress(self, name: str, episodes: int) -> None:
        """A run of this process reached ``episodes`` (``run_grid``'s ``on_progress``)."""
        with self._lock:
            self.running[name] = episodes

    def postfix(self) -> str:
        """The bar's note: the runs in progress and their training episodes (empty if none)."""
        with self._lock:
            running = dict(self.running)
        if not running:
            return ""
        trained = sum(running.values())
        budget = sum(self.budgets.get(name, 0) for name in running)
        return f"{len(running)} in progress: {trained:,} of {budget:,} training episodes"

    def _postfix(self) -> None:
        self.bar.set_postfix_str(self.postfix(), refresh=False)

    def _redraw(self) -> None:
        while not self._stop.wait(self.redraw_seconds):
            self._postfix()
            self.bar.refresh()
