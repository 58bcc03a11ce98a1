"""A case's run stages: each stage of the case file as the wave runs and DEM runs it is made of.

A regular wave train is periodic: a stage under it is one run stage, whose wave run's record (one
phase-averaged period) the DEM repeats for the stage's whole length. An irregular sea is not: a stage
under ``waves.spectrum = "jonswap"`` is a storm of distinct waves, made of as many sea realisations as its
length needs. Realisation j is ``waves.record_length`` long (the last one the remainder), is the sea of the
stage's spectrum with phases of its own (:func:`realisation_seed`, drawn from ``waves.phase_seed``), and
is computed over the mound as it then stands; so no wave repeats within a storm, and the DEM runs each
realisation's record once, carrying on from the previous realisation's particles.

Every realisation is one run stage: the run folder's ``stage-K`` holds its wave run, its DEM and its
porosity (:class:`~orchestrator.runtime.runfolder.RunLayout`), numbered through all of the case's stages.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orchestrator.case.config import Case

@dataclass(frozen=True)
class RunStage:
    """One wave run and the DEM run under its record: a regular stage, or one realisation of a storm."""

    number: int
    """1-based, through all the case's stages: the run folder's ``stage-<number>``."""
    case_stage: int
    """0-based index of the case file's stage it belongs to."""
    realisation: int
    """1-based within its case stage (1 for a regular stage)."""
    realisations: int
    """How many its case stage is made of."""
    duration: float
    """Seconds of DEM time under its record."""
    phase_seed: int | None
    """The seed of its sea's phases (None: regular waves)."""


def realisation_seed(phase_seed: int, case_stage: int, realisation: int) -> int:
    """The phases' seed of a storm's realisation: ``waves.phase_seed`` itself for the first realisation of the
    first stage (the sea the case names), a seed drawn from it (``numpy.random.SeedSequence`` with the stage and
    the realisation as its spawn key) for every other one, so that no two realisations of a run share a sea."""
    if case_stage == 0 and realisation == 1:
        return phase_seed
    sequence = np.random.SeedSequence(phase_seed, spawn_key=(case_stage, realisation))
    return int(sequence.generate_state(1, dtype=np.uint32)[0])


def plan(case: Case) -> tuple[RunStage, ...]:
    """Every run stage of ``case``, in order. Refuses the adaptive stages of regular waves, whose number is
    decided as the run goes (:mod:`orchestrator.pipeline.stages`)."""
    if case.stages_decided_as_run_goes:
        raise ValueError("adaptive stages of regular waves are decided as the run goes: there is no plan of them")
    stages: list[RunStage] = []
    for k, duration in enumerate(case.stage_durations):
        waves = case.stage_waves(k)
        if waves.spectrum == "regular":
            stages.append(RunStage(len(stages) + 1, k, 1, 1, duration, None))
            continue
        length, count = waves.record_period, waves.realisations(duration)
        for j in range(1, count + 1):
            part = min(length, duration - (j - 1) * length)
            stages.append(RunStage(len(stages) + 1, k, j, count, part, realisation_seed(waves.phase_seed, k, j)))
    return tuple(stages)


def run_stage_case(case: Case, stage: RunStage) -> Case:
    """The case as ``stage`` sees it: its case stage's waves (:meth:`Case.for_stage`), with the realisation's phases."""
    seen = case.for_stage(stage.case_stage)
    if stage.phase_seed is None:
        return seen
    return seen.model_copy(update={"waves": seen.waves.model_copy(update={"phase_seed": stage.phase_seed})})
