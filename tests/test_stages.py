"""The run's core budget: side-by-side chains hold their steps' ranks and never exceed the cores."""

from __future__ import annotations

import threading
import time

from orchestrator.stages import CoreBudget


def test_a_step_waits_until_its_ranks_are_free_and_the_budget_is_never_exceeded() -> None:
    budget, lock = CoreBudget(2), threading.Lock()
    held, peak, order = [0], [0], []

    def step(name: str, ranks: int, release: threading.Event | None = None) -> None:
        with budget.hold(ranks):
            with lock:
                held[0] += ranks
                peak[0] = max(peak[0], held[0])
                order.append(name)
            if release is not None:
                release.wait(5)
            with lock:
                held[0] -= ranks

    first_free = threading.Event()
    dems = [threading.Thread(target=step, args=(f"dem{i}", 1, first_free)) for i in (1, 2)]
    for thread in dems:
        thread.start()
    while len(order) < 2:
        time.sleep(0.01)
    waves = threading.Thread(target=step, args=("waves", 2))
    waves.start()
    time.sleep(0.2)
    assert order == ["dem1", "dem2"] or order == ["dem2", "dem1"], "the 2-rank step started on a busy budget"
    first_free.set()
    for thread in (*dems, waves):
        thread.join(5)
    assert order[-1] == "waves" and peak[0] == 2
