"""Configs of the RL experts (``experts`` section) and of episode generation (``rollouts`` section).

Units: samples = environment control steps (30 Hz) summed over all parallel envs.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import AfterValidator, Field, field_validator, model_validator

from padhoi.configuration_base import StrictConfig, location_field
from padhoi.motion.clip_ref import DEEPMIMIC, OMOMO_DEMO, ClipRef
from padhoi.sim.configuration_sim import SceneOverrides


def _registered_task(name: str) -> str:
    from padhoi.sim.tasks import check_task_name  # the task registry is the one task list

    return check_task_name(name)


def _task_names() -> tuple[str, ...]:
    from padhoi.sim.tasks import task_names

    return task_names()


Task = Annotated[str, AfterValidator(_registered_task)]
"""A registered task name (``padhoi.sim.tasks.task_names()``: carry, sit, climb, ...)."""


def _clip_ref(text: str) -> ClipRef | None:
    """``text`` parsed as a clip reference, None when it is not one (``load_reference`` refuses it at training time)."""
    try:
        return ClipRef.parse(text)
    except ValueError:
        return None


def _held_out(text: str, held_out: tuple[str, ...]) -> bool:
    """Whether the clip reference ``text`` names an evaluation clip (``padhoi.sim.reference.HELD_OUT_CLIPS``)."""
    ref = _clip_ref(text)
    return ref is not None and ref.kind != DEEPMIMIC and ref.clip in held_out


class CurriculumStage(SceneOverrides):
    """One curriculum stage: active until ``until_samples`` samples have been seen in total.

    Besides its own fields it takes any scene override (``SceneOverrides``: every ``TaskConfig`` field, e.g.
    ``start_distance``, ``reward_weights``, ``tracking_weight``), handed to the simulator's ``TaskConfig``
    (None = keep the task's value); ``rsi_prob`` and ``terminate_on_success`` always apply (defaults 0 / True).
    """

    name: str = Field(description="stage label, e.g. 'approach', 'lift', 'carry'")
    until_samples: int = Field(
        ge=1, description="stage ends once this many samples were seen in total (cumulative)"
    )
    w_goal: float = Field(0.5, ge=0, description="weight of the task reward r_G")
    w_style: float = Field(0.5, ge=0, description="weight of the AMP style reward r_S")
    rsi_prob: float = Field(
        0.0, ge=0, le=1, description="probability of reference-state initialisation at reset"
    )
    terminate_on_success: bool = Field(True, description="end the episode at success (RL only)")
    replay: float = Field(
        0.0,
        ge=0,
        le=1,
        description="fraction of training episodes started from an earlier stage's scenes and RSI (one of them, "
        "uniformly): keeps what the easier stages taught while this one trains (0 = none)",
    )

    def scene_overrides(self) -> dict[str, Any]:
        """The task-scene fields this stage changes beyond ``rsi_prob`` / ``terminate_on_success`` (``TaskConfig``
        names; the ones left None keep the task's value)."""
        own = set(CurriculumStage.model_fields) - set(SceneOverrides.model_fields)
        return {
            k: v
            for k, v in self.set_fields().items()
            if k not in own and k not in ("rsi_prob", "terminate_on_success")
        }

    @model_validator(mode="after")
    def _weights(self) -> CurriculumStage:
        if self.w_goal + self.w_style <= 0:
            raise ValueError(f"curriculum stage {self.name!r}: w_goal + w_style must be > 0")
        for f in ("start_distance", "goal_distance"):
            r = getattr(self, f)
            if r is not None and not 0 <= r[0] <= r[1]:
                raise ValueError(f"curriculum stage {self.name!r}: {f}={r} must satisfy 0 <= min <= max")
        return self


def _default_curriculum(task: str) -> tuple[CurriculumStage, ...]:
    """The task's own default curriculum (``Task.default_curriculum``: easy → paper-hard, close starts with RSI from
    the clips, then the paper's ranges with more AMP weight)."""
    from padhoi.sim.tasks import get_task

    return tuple(CurriculumStage(**stage) for stage in get_task(task).default_curriculum)


def recipe_path(name: str) -> Path:
    """An expert training recipe by name (``sit_reverse`` -> ``configs/experts/sit_reverse.toml``) or a path to a
    ``.toml`` file; a recipe is a ``TaskTrainConfig`` diff (over the defaults, or over the recipe it ``extends``)."""
    from padhoi.paths import CONFIG_DIR

    p = Path(name)
    if p.suffix == ".toml" and p.exists():
        return p
    cand = CONFIG_DIR / "experts" / f"{name}.toml"
    if not cand.exists():
        names = sorted(x.stem for x in (CONFIG_DIR / "experts").glob("*.toml"))
        raise ValueError(f"unknown expert recipe {name!r}: use one of {names} or a path to a .toml file")
    return cand


def load_recipe(name: str, **overrides: Any) -> TaskTrainConfig:
    """The ``TaskTrainConfig`` of recipe ``name`` (its ``extends`` chain resolved) with ``overrides`` on top."""
    return TaskTrainConfig.model_validate({"extends": name, **overrides})


class TaskTrainConfig(StrictConfig):
    """PPO + AMP hyper-parameters of one task's expert."""

    policy_hidden: tuple[int, ...] = Field(
        (128, 64),
        description="actor MLP widths (AMP uses 1024,512: eta_train 0.13 on 2 CPU cores; see bench_train.py)",
    )
    value_hidden: tuple[int, ...] = Field((128, 64), description="critic MLP widths")
    disc_hidden: tuple[int, ...] = Field((128, 64), description="discriminator MLP widths")
    n_envs: int = Field(64, ge=1, description="parallel scenes of the batched env")
    n_steps: int = Field(
        32, ge=2, description="control steps per env per PPO rollout (rollout = n_envs*n_steps samples)"
    )
    batch_size: int = Field(1024, ge=8, description="PPO minibatch size, samples")
    n_epochs: int = Field(4, ge=1, description="PPO epochs per rollout")
    learning_rate: float = Field(
        1e-4,
        gt=0,
        description="Adam learning rate of the policy/value (3e-4 gave KL ≈ 0.08 per update with std 0.08)",
    )
    target_kl: float | None = Field(
        0.03, gt=0, description="stop a rollout's PPO epochs early above 1.5× this KL (None = off)"
    )
    gamma: float = Field(
        0.99, gt=0, le=1, description="discount per control step (30 Hz; 0.99 ≈ 3 s horizon, AMP/TokenHSI)"
    )
    gae_lambda: float = Field(0.95, ge=0, le=1, description="GAE lambda")
    clip_range: float = Field(0.2, gt=0, description="PPO ratio clip")
    ent_coef: float = Field(0.0, ge=0, description="entropy bonus")
    log_std_init: float = Field(
        -2.5,
        description="initial log std of the Gaussian policy (normalised PD offsets; AMP: -2.9; -1 falls in 1 s)",
    )
    max_grad_norm: float = Field(1.0, gt=0, description="gradient clip norm")
    disc_objective: Literal["bce", "lsgan"] = Field(
        "bce",
        description="bce: r_S = -log(1 - D) clipped (paper formula); lsgan: AMP's max(0, 1 - 0.25 (d - 1)^2)",
    )
    disc_lr: float = Field(1e-4, gt=0, description="discriminator Adam learning rate")
    disc_updates: int = Field(8, ge=0, description="discriminator minibatch steps per rollout")
    disc_batch: int = Field(512, ge=8, description="discriminator minibatch (half reference, half policy)")
    grad_penalty: float = Field(5.0, ge=0, description="gradient-penalty weight on reference samples")
    logit_reg: float = Field(0.01, ge=0, description="weight decay of the discriminator's output layer")
    style_reward_clip: float = Field(5.0, gt=0, description="upper clip of r_S (bce: -log(1-D) is unbounded)")
    reference_clips: tuple[str, ...] | None = Field(
        ("walk", "run", "jump", "punch", "kick", "dance_a", "dance_b"),
        description="motion-prior and RSI clips: DeepMimic names, or 'omomo_demo:<clip>' for real mocap played back on the "
        "humanoid (AMP only); None = all 15 DeepMimic clips, incl. flips and rolls",
    )
    rsi_clips: tuple[str, ...] = Field(
        (),
        description="human-object clips for object-aware RSI, 'omomo_demo:<clip>' (the episode uses the clip's object at "
        "the clip's pose relative to the humanoid; it must be in the training objects); () = humanoid-only RSI",
    )
    rsi_clip_frac: float = Field(
        1.0,
        ge=0,
        le=1,
        description="fraction of RSI resets drawn from rsi_clips (the rest from reference_clips)",
    )
    rsi_held_frac: float = Field(
        0.0,
        ge=0,
        le=1,
        description="fraction of object-aware RSI resets drawn from the clips' held-and-lifted frames only "
        "(carry: start with the box in the hands; the rest from any valid frame)",
    )
    rsi_put_down_frac: float = Field(
        0.0,
        ge=0,
        le=1,
        description="fraction of object-aware RSI resets drawn from the clips' lowering phase (held "
        "frames within 1 s of the clip's put-down: a reverse curriculum for putting down); "
        "disjoint from rsi_held_frac",
    )
    fixed_log_std: float | None = Field(
        None,
        description="hold the policy's action log std at this value, not learned (AMP holds it fixed, at -2.9); "
        "applied on every start and resume; None = learned from log_std_init. A learned std can collapse: the sit "
        "run's fell to -3.7 (std 0.027) by 74M samples, and from the paper's starts it stood still",
    )
    warm_start_log_std: float | None = Field(
        None,
        description="after a warm start (init_from), set the policy's action log std to this (e.g. -2.0 for more "
        "exploration than the source expert's); None = keep the source's",
    )
    critic_warmup_samples: int = Field(
        0,
        ge=0,
        description="after a warm start from a shipped expert folder (actor + normaliser only, no critic): train "
        "only the critic for this many samples so that PPO's first updates see fitted values",
    )
    replay_size: int = Field(
        200_000, ge=1, description="policy-transition replay for the discriminator, transitions"
    )
    total_samples: int = Field(
        20_000_000, ge=1, description="training budget, samples (resuming counts what was seen)"
    )
    curriculum: tuple[CurriculumStage, ...] | None = Field(
        None, description="ordered stages; None = the task's default curriculum (approach → mid → full)"
    )
    eval_every_samples: int = Field(
        500_000, ge=1, description="evaluate + checkpoint every this many samples"
    )
    checkpoint_every_samples: int = Field(
        200_000, ge=1, description="write a resumable checkpoint every this many samples"
    )
    train_eval_episodes: int = Field(16, ge=1, description="episodes per periodic evaluation during training")

    @model_validator(mode="after")
    def _stages_sorted(self) -> TaskTrainConfig:
        st = self.curriculum or ()
        if any(b.until_samples <= a.until_samples for a, b in itertools.pairwise(st)):
            raise ValueError(
                "experts.<task>.curriculum: until_samples must increase strictly from stage to stage"
            )
        if self.rsi_held_frac + self.rsi_put_down_frac > 1.0 + 1e-9:
            raise ValueError(
                f"experts.<task>.rsi_held_frac + rsi_put_down_frac = {self.rsi_held_frac + self.rsi_put_down_frac} "
                "exceeds 1 (they split the object-aware RSI resets)"
            )
        if self.batch_size > self.n_envs * self.n_steps:
            raise ValueError(
                f"experts.<task>.batch_size={self.batch_size} exceeds the rollout n_envs*n_steps="
                f"{self.n_envs * self.n_steps}; lower batch_size or raise n_steps"
            )
        return self

    @field_validator("rsi_clips", "reference_clips")
    @classmethod
    def _no_held_out(cls, v: tuple[str, ...] | None) -> tuple[str, ...] | None:
        from padhoi.sim.reference import HELD_OUT_CLIPS

        bad = [c for c in v or () if _held_out(c, HELD_OUT_CLIPS)]
        if bad:
            raise ValueError(f"clips {bad} are held out for evaluation; do not train on them")
        return v

    @model_validator(mode="before")
    @classmethod
    def _recipe_and_legacy(cls, data: Any) -> Any:
        """``extends = "<recipe>"``: this config is a diff over that recipe (``configs/experts/<recipe>.toml``, which
        may extend another). Configs written before the one power penalty (shipped manifests) carry ``power_coef``:
        the value every run used (1e-5, now ``TaskConfig.power_coef``'s default) is dropped; another is refused."""
        if not isinstance(data, dict):
            return data
        if "extends" in data:
            from padhoi.configuration_base import load_toml_chain, merge_mappings

            own = {k: v for k, v in data.items() if k != "extends"}
            data = merge_mappings(load_toml_chain(recipe_path(data["extends"]), recipe_path), own)
        if "power_coef" in data:
            from padhoi.sim.configuration_sim import TaskConfig

            data = dict(data)
            value = float(data.pop("power_coef"))
            if abs(value - TaskConfig.model_fields["power_coef"].default) > 1e-12:
                raise ValueError(
                    f"power_coef={value:g}: the actuator-power penalty is one scene setting now; set it per curriculum "
                    "stage (curriculum[i].power_coef) instead"
                )
        return data

    def stages(self, task: str) -> tuple[CurriculumStage, ...]:
        return self.curriculum if self.curriculum else _default_curriculum(task)


class ExpertsConfig(StrictConfig):
    """The ``experts`` stage section: ship or train one expert per task."""

    source: Literal["shipped", "train"] = Field(
        "shipped",
        description="shipped: copy padhoi/assets/experts/<task>/ and evaluate; train: PPO+AMP from checkpoints",
    )
    tasks: tuple[Task, ...] = Field(default_factory=_task_names, description="tasks to provide experts for")
    train: dict[Task, TaskTrainConfig] = Field(
        default_factory=dict,
        description="per task, its PPO + AMP hyper-parameters (e.g. sit = { total_samples = 2e7 }); a task not named "
        "trains with the defaults",
    )
    eval_episodes: int = Field(8, ge=1, description="episodes per task for the stage's evaluation figures")
    device: Literal["cpu", "cuda", "auto"] = Field(
        "cpu", description="torch device for policy and discriminator"
    )
    torch_threads: int = Field(1, ge=1, description="torch intra-op threads (2-core machine: 1)")
    checkpoint_dir: str = location_field(
        ".padhoi/training", description="resumable checkpoints, one folder per task"
    )
    shipped_dir: str | None = location_field(
        None, description="folder of shipped experts; None = padhoi/assets/experts"
    )
    seed: int = Field(0, ge=0, description="training / evaluation seed")

    @model_validator(mode="before")
    @classmethod
    def _moved_task_sections(cls, data: Any) -> Any:
        if isinstance(data, dict):
            moved = sorted(k for k in data if k in _task_names())
            if moved:
                raise ValueError(
                    f"experts.{moved[0]}: per-task settings live under experts.train.{moved[0]} "
                    f"(e.g. [experts.train.{moved[0]}] or train = {{ {moved[0]} = {{ ... }} }})"
                )
        return data

    @field_validator("tasks")
    @classmethod
    def _unique(cls, v: tuple[str, ...]) -> tuple[str, ...]:
        if not v or len(set(v)) != len(v):
            raise ValueError(
                f"experts.tasks must be a non-empty list of distinct tasks from {list(_task_names())}, got {v}"
            )
        return v

    def task_config(self, task: str) -> TaskTrainConfig:
        """``task``'s hyper-parameters: ``train[task]``, or the defaults."""
        _registered_task(task)
        return self.train.get(task) or TaskTrainConfig()


class RolloutsConfig(StrictConfig):
    """The ``rollouts`` stage section: episodes of each expert over randomised scenes (D_phys)."""

    tasks: tuple[Task, ...] = Field(
        default_factory=_task_names, description="tasks to roll out (each needs an expert)"
    )
    episodes: dict[Task, Annotated[int, Field(ge=0)]] = Field(
        default_factory=dict,
        description="per task, episodes to roll out (paper: carry 400 boxes + 2,048 tables/chairs, sit 1,024, "
        "climb 1,024); a task not named rolls out default_episodes",
    )
    default_episodes: int = Field(64, ge=0, description="episodes of a task not named in episodes")
    episodes_per_chunk: int = Field(
        32, ge=1, description="episodes per chunk file = per stage part (one writer each)"
    )
    n_envs: int = Field(16, ge=1, description="parallel scenes while rolling out a chunk")
    deterministic: bool = Field(True, description="use the policy mean (True) or sample actions")
    seed: int = Field(0, ge=0, description="master seed; chunk k of task t depends only on (seed, t, k)")
    drop_falls: bool = Field(
        True, description="mark episodes where the humanoid fell as not kept (raw data stays)"
    )
    drop_failures: bool = Field(
        True,
        description="mark unsuccessful episodes as not kept (raw data stays); D_sim = kept episodes only, so "
        "by default a failed or fallen episode never reaches retarget, refine or the shards",
    )
    keep_success: Literal["any_frame", "strict"] = Field(
        "any_frame",
        description="the success drop_failures asks for: any_frame = the task's goal reached on some frame "
        "(sit: pelvis at the seat, climb: on top, carry: box at the goal); strict = the task's strict success "
        "(held >= 1 s, posture; padhoi.sim.tasks)",
    )
    min_frames: int = Field(30, ge=1, description="mark episodes shorter than this (frames) as not kept")
    video: bool = Field(
        True, description="render videos/<task>_success.mp4 (or <task>_best_no_success.mp4 if none succeeded)"
    )
    video_size: tuple[int, int] = Field(
        (480, 640),
        description="video height, width in pixels (480 x 640: the humanoid is ~220 px tall at the 4.5 m camera)",
    )
    scenes: dict[Task, SceneOverrides] = Field(
        default_factory=dict,
        description="per task, scene overrides (SceneOverrides: TaskConfig fields) of the paper's scene randomisation "
        "(e.g. climb = {start_distance = [0.5, 1.2], max_top_height = 0.3}); empty = paper ranges",
    )

    held_starts: dict[Task, str] = Field(
        default_factory=dict,
        description="per task, an 'omomo_demo:<clip>' whose held-and-lifted frames start every episode (object-aware "
        "RSI: carry starts with the box in both hands; the objects must hold the clip's box); empty = normal starts",
    )

    @model_validator(mode="after")
    def _scenes(self) -> RolloutsConfig:
        for task, clip in self.held_starts.items():
            from padhoi.sim.tasks import get_task

            if get_task(task).fixed_object:
                raise ValueError(
                    f"rollouts.held_starts.{task}: only a task that moves its object (carry) holds it"
                )
            ref = _clip_ref(clip)
            if ref is None or ref.kind != OMOMO_DEMO:
                raise ValueError(f"rollouts.held_starts.{task} = {clip!r}: use 'omomo_demo:<clip>'")
            from padhoi.sim.reference import HELD_OUT_CLIPS

            if _held_out(
                clip, HELD_OUT_CLIPS
            ):  # D_phys trains the diffusion model: keep evaluation clips out
                raise ValueError(
                    f"rollouts.held_starts.{task} = {clip!r} is held out for evaluation; pick a training clip"
                )
        for task in self.scenes:
            try:
                self.task_config(task)
            except (ValueError, TypeError) as exc:  # TypeError: a key 'task' (the task is the dict key)
                raise ValueError(f"rollouts.scenes.{task}: {exc}") from exc
        return self

    def episodes_for(self, task: str) -> int:
        return int(self.episodes.get(task, self.default_episodes))

    def task_config(self, task: str) -> Any:
        """The ``TaskConfig`` this stage rolls ``task`` out under: the paper's, with ``scenes[task]`` applied."""
        from padhoi.sim.configuration_sim import default_task_config

        held = {"rsi_prob": 1.0} if task in self.held_starts else {}
        scene = self.scenes[task].set_fields() if task in self.scenes else {}
        return default_task_config(task, **{**held, **scene})


__all__ = [
    "load_recipe",
    "recipe_path",
    "CurriculumStage",
    "ExpertsConfig",
    "RolloutsConfig",
    "Task",
    "TaskTrainConfig",
]
