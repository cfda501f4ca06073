"""The simulated DLR-like experiment as data sets: the building, its route, ONE camera
observation stream (rendered, light-filtered, detected, associated; cached by its hash), and one
odometry draw per Monte Carlo seed.

The camera sees the true poses, so the observation stream does not depend on the odometry
noise: it is materialised once per (light, filter) configuration and shared by every seed and
every estimator. A seed changes only the odometry noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import cached_property, lru_cache
from pathlib import Path

import numpy as np

from bench.core.dataset import Dataset
from bench.frontend.pipeline import NoiseModel, Optics, StreamConfig
from bench.frontend.stream import DEFAULT_CACHE, Stream, build_stream, to_dataset
from bench.sim.building import CEILING, CIRCLE_RADIUS, DATASET_NAME, DEFAULT_LIGHT, Building, build
from bench.sim.render import World
from bench.sim.route import Route, noisy_deltas, plan_and_drive
from estimators import Odometry
from estimators.models import between



@lru_cache(maxsize=4)
def _building(world_seed: int) -> Building:
    """The building of `world_seed`, built once per process for all the scenarios in it (a
    sweep's differ in light and filter only)."""
    return build(seed=world_seed)


@lru_cache(maxsize=4)
def _route(world_seed: int) -> Route:
    """The route through the building of `world_seed`, planned and driven once per process."""
    return plan_and_drive(_building(world_seed))


def world_of(building: Building) -> World:
    """What the camera renders of the building."""
    return World(
        landmarks=building.landmarks,
        polarity=building.polarity,
        walls=building.walls,
        lamps=building.lamps,
        sun=building.sun,
        ids=building.ids,
        lamp_height=CEILING,
        circle_radius=CIRCLE_RADIUS,
        texture_seed=0,
    )


def true_odometry(truth: np.ndarray) -> list[Odometry]:
    """The noiseless steps of the route (what the stream is keyed on; cov is a placeholder)."""
    cov = np.eye(3)
    return [Odometry(between(a, b), cov) for a, b in zip(truth[:-1], truth[1:])]


@dataclass(frozen=True)
class Scenario:
    """The building, the route driven through it and one camera configuration: by default the
    default camera and the noise model baked into the front-end; `optics` and `noise` set
    another camera and the model its stream states (`vslam-bench calibrate --psf`)."""

    light: float = DEFAULT_LIGHT
    use_filter: bool = True
    world_seed: int = 0
    image_seed: int = 0
    cache_dir: Path | None = DEFAULT_CACHE
    max_steps: int | None = None  # drive only the first steps of the route (quick runs, tests)
    optics: Optics | None = None
    noise: NoiseModel = NoiseModel()

    @cached_property
    def building(self) -> Building:
        return _building(self.world_seed)

    @cached_property
    def world(self) -> World:
        return world_of(self.building)

    @cached_property
    def route(self) -> Route:
        route = _route(self.world_seed)
        if self.max_steps is not None:
            route = replace(route, truth=route.truth[: self.max_steps + 1])
        return route

    @property
    def stream_config(self) -> StreamConfig:
        return StreamConfig(light=self.light, use_filter=self.use_filter, seed=self.image_seed, noise=self.noise,
                            optics=self.optics)

    def stream(self, quiet: bool = False) -> Stream:
        """The observation stream (built once, then read from the cache)."""
        truth = self.route.truth
        return build_stream(self.world, truth, true_odometry(truth), self.stream_config,
                            cache_dir=self.cache_dir, quiet=quiet)

    def sources(self, stream: Stream, seeds: Sequence[int], clutter: bool = False) -> list[SeedSource]:
        """Monte Carlo seeds `seeds` on `stream`, as sources of `bench.core.jobs.run_all`."""
        return [SeedSource(self, stream, seed, clutter) for seed in seeds]

    def dataset(self, seed: int, stream: Stream | None = None, clutter: bool = False) -> Dataset:
        """The data set of Monte Carlo seed `seed`: the shared stream, this seed's odometry;
        with `clutter`, the sightings the front-end's circle score passes, clutter included
        (`to_dataset`), for an association stage."""
        stream = self.stream(quiet=True) if stream is None else stream
        truth = self.route.truth
        deltas, cov = noisy_deltas(truth, np.random.default_rng(seed))
        return to_dataset(stream, truth, deltas, cov, self.world, name=DATASET_NAME, clutter=clutter)


@dataclass(frozen=True, eq=False)
class SeedSource:
    """Monte Carlo seed `seed` of `scenario` on its observation stream `stream` (a
    `bench.core.jobs.Source`: the stream travels to each worker once); with `clutter`, the
    sightings the circle score passes (`Scenario.dataset`)."""

    scenario: Scenario
    stream: Stream
    seed: int
    clutter: bool = False

    def dataset(self) -> Dataset:
        return self.scenario.dataset(self.seed, self.stream, self.clutter)
