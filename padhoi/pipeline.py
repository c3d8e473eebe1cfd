"""Stage registry, root config, profiles, and the stage runner (no Prefect here).

The runner resolves a stage's artifact key from its config sections, its upstream keys and its
code version; reuses a verified artifact with that key or computes it into a staging folder and
publishes it atomically. The Prefect flows in ``flows/`` call exactly these functions, so the
CLI, the Prefect UI and the tests share one notion of "reused".
"""

from __future__ import annotations

import importlib
import json
import time
import tomllib
import uuid
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, Field, ValidationError

from padhoi.body.configuration_body import BodyConfig
from padhoi.configuration_base import StrictConfig, key_dump, load_toml_chain
from padhoi.configuration_pipeline import RunnerConfig, ScheduleConfig, StoreConfig
from padhoi.dataset.configuration_dataset import ShardsConfig
from padhoi.diffusion.configuration_diffusion import DiffusionConfig, EvaluateConfig
from padhoi.motion.configuration_motion import MotionsConfig
from padhoi.objects.configuration_objects import ObjectsConfig
from padhoi.paper_report import PaperConfig
from padhoi.paths import CONFIG_DIR, cache_root
from padhoi.retarget.configuration_retarget import (
    BodyShapeConfig,
    RefineConfig,
    RetargetApplyConfig,
    RetargeterTrainConfig,
    RetargetEvalConfig,
)
from padhoi.rl.configuration_rl import ExpertsConfig, RolloutsConfig
from padhoi.sim.configuration_sim import SimConfig
from padhoi.stage import StageContext, StageSpec, stage_code_version
from storage import ArtifactRef, ArtifactStore, RunLease, artifact_key
from storage.hashing import file_fingerprint

# Stage modules in pipeline order; each exports StageSpec objects named *_STAGE.
STAGE_MODULES: tuple[str, ...] = (
    "padhoi.objects.stage",
    "padhoi.motion.stage",
    "padhoi.retarget.stage",
    "padhoi.rl.stage",
    "padhoi.dataset.stage",
    "padhoi.diffusion.stage",
)


# --------------------------------------------------------------------------- root config
def _section(cls: type[BaseModel]) -> Any:
    return Field(default_factory=cls)


class PadhoiConfig(StrictConfig):
    """The resolved configuration of a whole run: one section per component."""

    profile: str = Field("default", description="Profile name this config was resolved from.")
    store: StoreConfig = _section(StoreConfig)
    runner: RunnerConfig = _section(RunnerConfig)
    schedule: ScheduleConfig = _section(ScheduleConfig)
    # shared sections (read by several stages)
    body: BodyConfig = _section(BodyConfig)
    sim: SimConfig = _section(SimConfig)
    # stage sections, in pipeline order
    objects: ObjectsConfig = _section(ObjectsConfig)
    motions: MotionsConfig = _section(MotionsConfig)
    body_shape: BodyShapeConfig = _section(BodyShapeConfig)
    retargeter: RetargeterTrainConfig = _section(RetargeterTrainConfig)
    experts: ExpertsConfig = _section(ExpertsConfig)
    rollouts: RolloutsConfig = _section(RolloutsConfig)
    retarget: RetargetApplyConfig = _section(RetargetApplyConfig)
    refine: RefineConfig = _section(RefineConfig)
    retarget_eval: RetargetEvalConfig = _section(RetargetEvalConfig)
    shards: ShardsConfig = _section(ShardsConfig)
    diffusion: DiffusionConfig = _section(DiffusionConfig)
    evaluate: EvaluateConfig = _section(EvaluateConfig)
    # the paper flow's experiments (overrides of this profile; padhoi.paper_report)
    paper: PaperConfig = _section(PaperConfig)


class ConfigError(ValueError):
    """A profile or override that does not validate; the message names each field and the fix."""


def _parse_value(text: str) -> Any:
    """Parse an override value: TOML/JSON literal if it is one, else the bare string."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        try:
            return json.loads(text)
        except json.JSONDecodeError:
            return text


def _set_dotted(data: dict[str, Any], dotted: str, value: Any) -> None:
    parts = dotted.split(".")
    node = data
    for p in parts[:-1]:
        node = node.setdefault(p, {})
        if not isinstance(node, dict):
            raise ConfigError(f"--set {dotted}: {p!r} is not a section")
    node[parts[-1]] = value


def profile_path(profile: str) -> Path:
    """Resolve a profile name (``smoke``) or a path to a TOML file."""
    p = Path(profile)
    if p.suffix == ".toml" and p.exists():
        return p
    cand = CONFIG_DIR / f"{profile}.toml"
    if not cand.exists():
        names = sorted(x.stem for x in CONFIG_DIR.glob("*.toml"))
        raise ConfigError(f"unknown profile {profile!r}: use one of {names} or a path to a .toml file")
    return cand


def load_raw_profile(profile: str) -> dict[str, Any]:
    """A profile's tables with its ``extends`` chain merged under them (a loop is a ``ConfigError``)."""
    path = profile_path(profile)
    try:
        data = load_toml_chain(path, lambda parent: profile_path(parent))
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    data.setdefault("profile", path.stem)
    return data


def format_validation_error(exc: ValidationError, source: str) -> str:
    lines = [f"invalid configuration ({source}):"]
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"])
        if err["type"] == "extra_forbidden":
            lines.append(f"  - {loc}: unknown key; remove it or fix its spelling (see the config class docs)")
        else:
            lines.append(f"  - {loc}: {err['msg']} (got {err.get('input')!r})")
    return "\n".join(lines)


def load_config(
    profile: str = "smoke",
    overrides: Iterable[str] = (),
    config_cls: type[PadhoiConfig] = PadhoiConfig,
) -> PadhoiConfig:
    """Profile TOML (+ ``extends``) + ``key.sub=value`` overrides -> validated config."""
    data = load_raw_profile(profile)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key.path=value")
        k, v = item.split("=", 1)
        _set_dotted(data, k.strip(), _parse_value(v.strip()))
    try:
        return config_cls.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(format_validation_error(exc, f"profile {profile!r}")) from None


# --------------------------------------------------------------------------- registry
_REGISTERED: dict[str, StageSpec] = {}


@cache
def _builtin_stages() -> dict[str, StageSpec]:
    out: dict[str, StageSpec] = {}
    for mod_name in STAGE_MODULES:
        mod = importlib.import_module(mod_name)
        for attr in sorted(dir(mod)):
            obj = getattr(mod, attr)
            if attr.endswith("_STAGE") and isinstance(obj, StageSpec):
                out[obj.name] = obj
    return out


def register_stage(spec: StageSpec) -> None:
    """Add (or replace) a stage in this process's registry, e.g. a user's own stage plugin.

    Its ``config_section`` must name a section of the root config.
    """
    _REGISTERED[spec.name] = spec


def default_stages() -> dict[str, StageSpec]:
    """All stages by name: the built-in ones (pipeline order) plus any registered."""
    return {**_builtin_stages(), **_REGISTERED}


def stage_order(stages: Mapping[str, StageSpec], targets: Iterable[str] | None = None) -> list[str]:
    """Topological order of the targets and everything upstream of them."""
    targets = list(targets) if targets else list(stages)
    order: list[str] = []
    visiting: set[str] = set()

    def visit(name: str) -> None:
        if name in order:
            return
        if name not in stages:
            raise KeyError(f"unknown stage {name!r}; known: {sorted(stages)}")
        if name in visiting:
            raise ValueError(f"stage cycle through {name!r}")
        visiting.add(name)
        for up in stages[name].upstream:
            visit(up)
        visiting.discard(name)
        order.append(name)

    for t in targets:
        visit(t)
    return order


# --------------------------------------------------------------------------- runner
def _key_dump(section: BaseModel) -> dict[str, Any]:
    """What of a config section enters artifact keys (fields marked NOT_HASHED or LOCATION stay out)."""
    return key_dump(section)


@dataclass
class StageRun:
    """Outcome of one stage: its artifact and whether it was computed now or reused."""

    ref: ArtifactRef
    status: Literal["computed", "reused"]
    duration_s: float
    figures: dict[str, Any] = field(default_factory=dict)


@dataclass
class StagePlan:
    """Everything needed to run one stage, resolved from config and upstream refs."""

    spec: StageSpec
    key: str
    config_json: dict[str, Any]
    code_ver: str
    upstream: dict[str, ArtifactRef]


@dataclass
class StageAttempt:
    """A stage being computed: its plan, the staging folder its parts and finish write into, the wall-clock start
    (``time.time()``, s) and its part count (0 = unpartitioned)."""

    plan: StagePlan
    staging: Path
    started: float
    parts: int


class Pipeline:
    """Binds a config, a store and a stage registry."""

    def __init__(
        self,
        config: PadhoiConfig,
        store: ArtifactStore | None = None,
        stages: Mapping[str, StageSpec] | None = None,
    ) -> None:
        self.config = config
        self.store = store or ArtifactStore(config.store.root, cache_dir=cache_root() / "artifacts")
        self.stages = dict(stages) if stages is not None else default_stages()
        self._lease: RunLease | None = None  # the in-progress registration of the current run, if any

    @contextmanager
    def lease(self, run_id: str | None = None, info: dict[str, Any] | None = None) -> Iterator[RunLease]:
        """Register a run as in progress in the store for the block (``gc`` leaves its artifacts and
        staging folders alone); nested calls reuse the outer lease."""
        if self._lease is not None:
            yield self._lease
            return
        with self.store.lease(run_id, {"profile": self.config.profile, **(info or {})}) as lease:
            self._lease = lease
            try:
                yield lease
            finally:
                self._lease = None

    def register(self, plan: StagePlan) -> None:
        """Name a stage's artifact and its upstream in the current lease (before using them)."""
        if self._lease is not None:
            self._lease.add([(plan.spec.name, plan.key), *((u, r.key) for u, r in plan.upstream.items())])

    def section(self, name: str) -> BaseModel:
        try:
            return getattr(self.config, name)
        except AttributeError:
            raise ConfigError(f"config has no section {name!r} (needed by a stage)") from None

    def plan(self, name: str, upstream: Mapping[str, ArtifactRef]) -> StagePlan:
        spec = self.stages[name]
        missing = [u for u in spec.upstream if u not in upstream]
        if missing:
            raise ValueError(f"stage {name!r} needs upstream artifacts {missing}")
        section = self.section(spec.config_section)
        cfg_json = {
            "section": _key_dump(section),
            "shared": {s: _key_dump(self.section(s)) for s in spec.shared_sections},
        }
        if spec.external_inputs is not None:
            # by content (file name + fingerprint), not location: the same files installed elsewhere give the same key
            cfg_json["external"] = sorted(
                f"{Path(p).name}:{file_fingerprint(p)}" for p in spec.external_inputs(section)
            )
        cv = stage_code_version(spec)  # import closure of the stage's code (padhoi.stage.stage_code_closure)
        ups = {u: upstream[u] for u in spec.upstream}
        key = artifact_key(name, spec.schema_version, cfg_json, {u: r.key for u, r in ups.items()}, cv)
        return StagePlan(spec, key, cfg_json, cv, ups)

    def is_cached(self, plan: StagePlan) -> bool:
        return self.store.is_valid(plan.spec.name, plan.key, deep=self.config.store.verify_deep)

    def context(
        self, plan: StagePlan, out_dir: Path, progress: Callable[[float, str], None] | None = None
    ) -> StageContext:
        spec = plan.spec
        ctx = StageContext(
            config=self.section(spec.config_section),
            inputs={u: self.store.open_local(r, verify=False) for u, r in plan.upstream.items()},
            out_dir=Path(out_dir),
            upstream_keys={u: r.key for u, r in plan.upstream.items()},
            shared={s: self.section(s) for s in spec.shared_sections},
        )
        if progress is not None:
            ctx.progress = progress
        return ctx

    def publish(
        self, plan: StagePlan, staging: Path, figures: dict[str, Any], duration: float
    ) -> ArtifactRef:
        return self.store.publish(
            staging,
            stage=plan.spec.name,
            key=plan.key,
            schema_version=plan.spec.schema_version,
            config=plan.config_json,
            upstream={u: r.key for u, r in plan.upstream.items()},
            code_version=plan.code_ver,
            figures=figures,
            duration_s=duration,
        )

    def run_stage(
        self,
        name: str,
        upstream: Mapping[str, ArtifactRef],
        force: bool = False,
        progress: Callable[[float, str], None] | None = None,
        part_map: Callable[[Callable[[int], dict[str, Any]], int], list[dict[str, Any]]] | None = None,
    ) -> StageRun:
        """Reuse the stage's verified artifact or compute and publish it.

        ``part_map(fn, n)`` runs a partitioned stage's parts (default: sequentially here); the
        flows pass one that fans them out over the Prefect task runner.
        """
        plan = self.plan(name, upstream)
        with self.lease(f"stage-{name}-{uuid.uuid4().hex[:12]}"):
            self.register(plan)
            if not force and self.is_cached(plan):
                return self._reused(plan)
            with self.store.key_lock(
                name, plan.key
            ):  # one run computes a key; the others wait, then reuse it
                if not force and self.is_cached(plan):
                    return self._reused(plan)
                return self._compute(plan, progress, part_map)

    def _reused(self, plan: StagePlan) -> StageRun:
        man = self.store.manifest(plan.spec.name, plan.key)
        return StageRun(self.store.ref(plan.spec.name, plan.key), "reused", 0.0, man.figures)

    def _compute(
        self,
        plan: StagePlan,
        progress: Callable[[float, str], None] | None,
        part_map: Callable[[Callable[[int], dict[str, Any]], int], list[dict[str, Any]]] | None,
    ) -> StageRun:
        """Compute a planned stage in this process: begin, its parts through ``part_map`` (default: in order), finish."""
        attempt = self.begin(plan)
        runner = part_map or (lambda fn, k: [fn(i) for i in range(k)])
        try:
            figs = (
                list(runner(lambda i: self.run_part(attempt, i, progress), attempt.parts))
                if attempt.parts
                else []
            )
        except BaseException:
            self.abort(attempt)
            raise
        return self.finish(attempt, figs, progress)

    # The one compute path, shared by the in-process runner (``_compute``) and the Prefect flows (``flows.pipeline``,
    # whose part and finish tasks may run in other processes: a ``StageAttempt`` is rebuilt there from its fields).
    def begin(self, plan: StagePlan) -> StageAttempt:
        """Start computing ``plan``: a fresh staging folder (named in the current lease) and the part count."""
        staging = self.store.staging_dir()
        if self._lease is not None:
            self._lease.add(staging=[staging])
        spec = plan.spec
        try:
            parts = (
                int(spec.num_parts(self.context(plan, staging)))
                if spec.num_parts is not None and spec.run_part is not None
                else 0
            )
        except BaseException:
            self.store.discard(staging)
            raise
        return StageAttempt(plan, staging, time.time(), parts)

    def run_part(
        self, attempt: StageAttempt, index: int, progress: Callable[[float, str], None] | None = None
    ) -> dict[str, Any]:
        """Part ``index`` of a partitioned stage into the attempt's staging folder (one writer per part)."""
        return attempt.plan.spec.run_part(self.context(attempt.plan, attempt.staging, progress), index) or {}

    def finish(
        self,
        attempt: StageAttempt,
        part_figures: Iterable[dict[str, Any]] = (),
        progress: Callable[[float, str], None] | None = None,
    ) -> StageRun:
        """The stage's ``run`` over its staging folder (with its parts' figures), then publish atomically; any
        failure discards the staging folder."""
        plan = attempt.plan
        try:
            ctx = self.context(plan, attempt.staging, progress)
            ctx.part_figures = list(part_figures)
            figures = plan.spec.run(ctx) or {}
            duration = time.time() - attempt.started
            ref = self.publish(plan, attempt.staging, figures, duration)
        except BaseException:
            self.abort(attempt)
            raise
        return StageRun(ref, "computed", duration, figures)

    def abort(self, attempt: StageAttempt) -> None:
        """Drop a failed attempt's staging folder (nothing of it was published)."""
        self.store.discard(attempt.staging)

    def run(self, targets: Iterable[str] | None = None, force: Iterable[str] = ()) -> dict[str, StageRun]:
        """Run targets and their upstream sequentially in this process (no Prefect)."""
        force = set(force)
        results: dict[str, StageRun] = {}
        with self.lease():
            for name in stage_order(self.stages, targets):
                ups = {u: results[u].ref for u in self.stages[name].upstream}
                results[name] = self.run_stage(name, ups, force=name in force)
        return results
