"""The ``onn-jax`` commands that put a controller on a robot: ``rollout``, and the
walking phase of ``train --fitness mjx``, with the robot of ``--robot``/``--map`` (the
project's biped by default). Heavy imports wait inside each function, as in
:mod:`cli.commands`."""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
from typing import NamedTuple

from onn_jax._src.cli import console, write
from onn_jax._src.fields import MAX_COUNT
from onn_jax._src.host import check_host


def load_robot(args, setpoints):
    """The robot of ``--robot`` and ``--map`` (default: the project's biped) with its
    outputs at ``setpoints (J,)`` (a robot's default pose where None)."""
    from onn_jax._src.sim.robot import MappingError, make_robot
    from onn_jax._src.sim.rollout import make_biped

    if (args.robot is None) != (args.map is None):
        raise ValueError("--robot and --map go together: the MJCF and its mapping")
    if args.robot is None:
        return make_biped(setpoints)
    try:
        return make_robot(args.robot, args.map, setpoints=setpoints)
    except MappingError as err:
        raise ValueError(f"--robot {args.robot} --map {args.map}: {err}") from None


def robot_network(spec, robot):
    """``spec`` checked against the robot's outputs and control period."""
    from onn_jax._src.sim.rollout import check_network

    try:
        check_network(spec, robot)
    except ValueError as err:
        raise ValueError(f"--robot: {err}") from None


def check_robot(args, spec) -> None:
    """``--robot``/``--map`` (or the biped) checked against the network ``spec``."""
    if args.robot is None and args.map is None:
        if args.preset != "biped":
            raise ValueError("--fitness mjx on the built-in biped needs --preset biped")
        return
    robot_network(spec, load_robot(args, None))  # no set points: any pose will do


def train_walking(args, spec, params, t, y) -> int:
    """Second phase of ``train --fitness mjx``: PSO on the walking score (NG-PSO,
    the eNAC term, with ``--estimator enac``)."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from onn_jax._src.cli.commands import config_from
    from onn_jax._src.network import closed_form
    from onn_jax._src.sim.learn import train_walking
    from onn_jax._src.sim.rollout import RolloutConfig
    from onn_jax._src.training.config import WalkTrainConfig

    estimator = "enac" if args.estimator == "enac" else "none"
    config = config_from(WalkTrainConfig, args, "walk_", estimator=estimator)
    scoring = RolloutConfig(w_fall=args.walk_fall_weight)
    robot = load_robot(args, np.asarray(closed_form(spec, params, jnp.zeros(1)))[0])
    if not args.quiet:
        print(
            f"walking {config.method}: {config.num_particles} controllers a "
            f"generation, {config.horizon:g} s rollouts on {config.engine} (the first "
            "generation compiles; about a minute on a 2-core CPU)", file=sys.stderr,
        )  # fmt: skip

    def progress(iteration, best):
        if not args.quiet:
            print(
                f"walking {config.method} {iteration}/{config.iterations}: best "
                f"{-best:.4f} (walking score minus imitation error; higher is better)",
                file=sys.stderr,
            )

    res = train_walking(
        jax.random.key(args.seed + 1), robot, spec, params, t, y, config,
        callback=progress, rollout_config=scoring,
    )  # fmt: skip
    path = os.path.join(args.out, "controller.npz")
    info = {
        "score": res.score, "history": res.history.tolist(),
        "wall_time_s": res.wall_time, "config": dataclasses.asdict(config),
        # The biped's model and fall band are its own; another robot's are its map's.
        "scoring": dataclasses.asdict(scoring) if args.robot is None else {
            k: getattr(scoring, k) for k in ("w_fall", "w_track", "w_cot")
        },
        "robot": args.robot or "the built-in biped",
        "map": args.map,
    }  # fmt: skip
    write.write_controller(path, res.params, res.gains, info)
    print(
        f"walking score {res.score:.3f} (higher is better; see onn-jax rollout) "
        f"after {config.iterations} iterations"
    )
    print(
        f"wrote {path} and controller.json (evaluate: onn-jax rollout --params {path})"
    )
    return 0


# -- rollout ------------------------------------------------------------------------

# What ``rollout`` prints and writes: unit, meaning.
ROLLOUT_FIELDS = {
    "rollouts": ("", "controllers rolled out (one controller, repeated)"),
    "seconds": ("s", "simulated time of each rollout"),
    "push_max_n": ("N", "largest random push on the torso (0: none)"),
    "start_noise": ("", "noise on the initial coordinates and velocities (0: none)"),
    "engine": ("", "physics engine: MJX or MuJoCo's C engine"),
    "open_loop": ("", "feedback gains set to zero"),
    "share_walking": ("", "share of rollouts that never fell and moved forward"),
    "mean_speed_m_s": ("m/s", "forward travel over the simulated time"),
    "mean_distance": ("m", "torso forward travel while upright"),
    "mean_time_alive": ("s", "time before the first fall (the whole rollout if none)"),
    "mean_fell": ("", "share of rollouts that fell"),
    "mean_tracking_rmse": ("rad", "joint angles against the network's set points"),
    "mean_effort": ("J", "mechanical work of the servos, sum |torque x speed| dt"),
    "mean_cost_of_transport": ("", "effort / (weight x distance); lower is better"),
    "mean_score": ("", "walking score: distance, staying up, tracking, effort"),
}


def rollout(args: argparse.Namespace) -> int:
    """``onn-jax rollout``: walking metrics of a controller, frames and a GIF."""
    import jax
    import jax.numpy as jnp
    import numpy as np

    from onn_jax._src.network import NetworkSpec, closed_form
    from onn_jax._src.sim.controller import load_controller, load_spec, walker_params
    from onn_jax._src.sim.inputs import FeedbackGains, Push, Start
    from onn_jax._src.sim.rollout import rollout

    if not args.params and args.robot is not None:
        raise ValueError(
            "--robot needs --params: a controller trained for that robot (onn-jax "
            "train --fitness mjx --robot FILE.xml --map MAP.json writes one)"
        )
    if not args.params:
        params, gains = walker_params()
    elif os.path.isdir(args.params):
        raise ValueError(f"--params {args.params} is a directory, not an .npz file")
    elif not os.path.exists(args.params):
        raise ValueError(f"--params: no such file {args.params}")
    else:
        params, gains = load_controller(args.params)
    # A controller of onn-jax control keeps its network; others are the biped preset.
    spec = load_spec(args.params) if args.params else None
    if spec is None:
        spec = NetworkSpec.biped(neurons_per_joint=params.w.shape[-1])
    if params.w.shape[0] != spec.num_joints:
        raise ValueError(
            f"--params: the network has {spec.num_joints} joints, the controller "
            f"{params.w.shape[0]}"
        )
    robot = load_robot(args, np.asarray(closed_form(spec, params, jnp.zeros(1)))[0])
    robot_network(spec, robot)
    if args.open_loop:  # no feedback: zero gains of the mapping's own sensors
        gains = FeedbackGains.zeros(
            spec, num_sensors=robot.map.num_sensors, dtype=gains.pa.dtype
        )
    elif gains.pa.shape[0] != robot.map.num_sensors:
        raise ValueError(
            f"--params: the controller's gains weigh {gains.pa.shape[0]} sensors, "
            f"the robot's mapping has {robot.map.num_sensors}"
        )
    steps = round(args.seconds / spec.dt)
    if steps > MAX_COUNT:
        raise ValueError(
            f"--seconds must be at most {MAX_COUNT * spec.dt:.4g} ({MAX_COUNT} control "
            f"steps of {spec.dt:g} s), got {args.seconds:g}"
        )
    n = args.rollouts
    # A rollout's controller (float32, batched) and its engine's state buffers.
    leaves = jax.tree.leaves((params, gains))
    model = robot.model
    state = model.nq + model.nv + model.na + model.nu + model.nsensordata
    each = 8 * sum(int(np.size(x)) for x in leaves) + 128 * state
    check_host(n * each, f"a batch of {n} rollouts", each=each, unit="rollouts")
    batch = jax.tree.map(lambda x: jnp.broadcast_to(x, (n,) + x.shape), (params, gains))
    push = start = None
    k_push = jax.random.key(args.seed)  # the pushes of earlier versions, kept
    k_start = jax.random.fold_in(k_push, 1)
    if args.push > 0:
        push = Push.random(k_push, n, args.push, args.seconds)
    if args.start_noise > 0:
        start = Start.noisy(k_start, robot, n, args.start_noise)
    with write.output_directory(args.out) as out:
        engine = args.walk_engine
        text = f"{n} rollout{'s' * (n > 1)} of {args.seconds:g} s on {engine}"
        verb = "running" if engine == "cpu" else "compiling and running"
        with console.step(f"{verb} {text}", args.quiet):
            metrics = rollout(
                robot, spec, batch[0], steps, batch[1], push, engine=engine,
                start=start,
            )  # fmt: skip
        table = {
            k: np.asarray(v, np.float64)
            for k, v in metrics._asdict().items()
            if k != "task_return"  # no task here: the walking measures only
        }
        walking = (~table["fell"].astype(bool)) & (table["distance"] > 0)
        summary = {
            "rollouts": n,
            "seconds": args.seconds,
            "push_max_n": args.push,
            "start_noise": args.start_noise,
            "engine": engine,
            "open_loop": bool(args.open_loop),
            "share_walking": float(np.mean(walking)),
            "mean_speed_m_s": float(np.mean(table["distance"] / args.seconds)),
            **{f"mean_{k}": float(np.mean(v)) for k, v in table.items()},
        }
        write.write_json(
            os.path.join(out, "rollout.json"),
            {
                **summary,
                "units": {k: u for k, (u, _) in ROLLOUT_FIELDS.items()},
                "meanings": {k: m for k, (_, m) in ROLLOUT_FIELDS.items()},
            },
        )
        width = max(len(k) for k in summary)
        for k, v in summary.items():
            unit, meaning = ROLLOUT_FIELDS[k]
            value = f"{v:.4g}" if isinstance(v, float) else str(v)
            print(f"{k:{width}s}  {value:>9s} {unit:4s} {meaning}")
        if args.gif or args.frames:
            from onn_jax._src.sim.render import render_frames

            one = jax.tree.map(lambda x: x[:1], batch)
            every = 4
            with console.step(
                "rendering the first rollout on the C engine", args.quiet
            ):
                first = None if start is None else Start(*(x[:1] for x in start))
                _, (qpos, _) = rollout(
                    robot, spec, one[0], steps, one[1], engine="cpu", record=True,
                    start=first,
                )  # fmt: skip
                frames = render_frames(robot.model, qpos[0], every=every)
            times = np.arange(len(frames)) * every * spec.dt
            for path in write.write_frames(
                out, robot.model, frames, times, gif=args.gif, strip=args.frames
            ):
                print(f"wrote {path}")
        print(f"wrote {os.path.join(out, 'rollout.json')}")
    return 0


# -- control and evaluate -------------------------------------------------------------


def suite_robot(name: str, sensors: str):
    """The robot, its mapping, the reward and the domain facts of the suite's task
    ``name``, the robot reading ``sensors`` (:func:`onn_jax.suite.suite_mapping`)."""
    from onn_jax._src.sim.robot import make_robot
    from onn_jax._src.sim.suite import suite_mapping, suite_model, suite_task
    from onn_jax._src.sim.tasks import DOMAINS, split_name

    domain, _ = split_name(name)
    model = suite_model(name)
    mapping = suite_mapping(name, sensors=sensors)
    robot = make_robot(model, mapping)
    return robot, mapping, suite_task(name, model), DOMAINS[domain]


class _Task(NamedTuple):
    """What ``onn-jax control`` trains on: the robot, its mapping, the reward, its
    name, the episode's control steps, ``draw(seeds) -> Start`` and ``score(spec,
    params, gains, horizon) -> summary`` on held-out episodes, and the record's
    entries naming the task."""

    robot: object
    mapping: dict
    reward: object
    name: str
    episode_steps: int
    draw: object
    score: object
    record: dict


def _suite_task(args) -> _Task:
    from onn_jax._src.sim.suite import evaluate, suite_starts

    if args.start_noise is not None:
        raise ValueError(
            "--start-noise is for --robot: a suite task has its own starts"
        )
    robot, mapping, task, facts = suite_robot(args.suite, args.sensors or "state")

    def score(spec, params, gains, horizon):
        del horizon  # the suite's own episodes
        return evaluate(
            spec, params, gains, task=args.suite, protocol=args.protocol,
            episodes=args.episodes, seed=args.seed, mapping=mapping,
        ).summary()  # fmt: skip

    return _Task(
        robot, mapping, task, args.suite, facts.episode_steps,
        lambda seeds: suite_starts(args.suite, seeds, args.protocol), score,
        {"suite": args.suite, "protocol": args.protocol},
    )  # fmt: skip


def _robot_task(args) -> _Task:
    import jax
    import numpy as np

    from onn_jax._src.sim.control import noisy_starts, task_returns
    from onn_jax._src.sim.reward import mapped_task
    from onn_jax._src.sim.robot import MappingError, load_mapping
    from onn_jax._src.sim.suite import SuiteReturns

    if args.sensors is not None:
        raise ValueError(
            "--sensors is for --suite: a robot's sensors are its mapping's"
        )
    if args.protocol != "suite":
        raise ValueError(
            "--protocol is for --suite: a robot's starts are its pose with "
            "--start-noise"
        )
    robot = load_robot(args, None)
    mapping = load_mapping(args.map)
    try:
        task = mapped_task(robot.model, mapping, robot.map)
    except MappingError as err:
        raise ValueError(f"--map {args.map}: {err}") from None
    name = os.path.splitext(os.path.basename(args.robot))[0]
    noise = 0.1 if args.start_noise is None else args.start_noise

    def score(spec, params, gains, horizon):
        seeds = args.seed * args.episodes + np.arange(args.episodes)
        one = jax.tree.map(lambda x: x[None], (params, gains))
        returns = task_returns(
            robot, spec, *one, task, noisy_starts(robot, seeds, noise), horizon
        )[0]
        return SuiteReturns(
            np.asarray(returns, float), f"noise {noise:g}", name
        ).summary()

    return _Task(
        robot, mapping, task, name, 1000,
        lambda seeds: noisy_starts(robot, seeds, noise), score,
        {"robot": args.robot, "map": args.map, "start_noise": noise},
    )  # fmt: skip


def _warm_start(path, spec, robot):
    """``--init``'s controller, checked against the network and the robot's sensors
    (None, None without one)."""
    from onn_jax._src.sim.controller import load_controller, load_spec

    if path is None:
        return None, None
    if not os.path.exists(path):
        raise ValueError(f"--init: no such file {path}")
    params, gains = load_controller(path)
    stored = load_spec(path)
    if stored != spec:

        def size(s):
            return (
                f"{s.num_joints} x {s.neurons_per_joint} neurons, v1_max {s.v1_max:g}"
            )

        raise ValueError(
            f"--init {path}: its network ("
            f"{'none stored' if stored is None else size(stored)}) is not this run's "
            f"({size(spec)}); give a controller written by onn-jax control with the "
            "same robot, --neurons and --max-frequency"
        )
    if gains.pa.shape[0] != robot.map.num_sensors:
        raise ValueError(
            f"--init {path}: its gains read {gains.pa.shape[0]} sensors, the robot's "
            f"mapping {robot.map.num_sensors}"
        )
    return params, gains


def control(args: argparse.Namespace) -> int:
    """``onn-jax control``: a controller learnt from a task's own return (a suite
    task, or the reward of a robot's mapping)."""
    import jax

    from onn_jax._src.cli.commands import config_from
    from onn_jax._src.sim.control import (
        robot_spec,
        train_control,
        training_seeds,
        validation_seeds,
    )
    from onn_jax._src.sim.controller import save_controller
    from onn_jax._src.training.config import ControlConfig

    if (args.suite is None) == (args.robot is None and args.map is None):
        raise ValueError(
            "give --suite DOMAIN-TASK, or --robot R.xml with --map M.json (a mapping "
            "with a reward)"
        )
    config = config_from(ControlConfig, args, "control_")
    t = _suite_task(args) if args.suite is not None else _robot_task(args)
    horizon = config.horizon or t.episode_steps
    config = dataclasses.replace(config, horizon=horizon)
    spec = robot_spec(t.robot, args.neurons, args.max_frequency)
    with write.output_directory(args.out) as out:
        seeds = training_seeds(args.seed, config.starts, 0)
        validation, held_aside = None, []
        with console.step(
            f"drawing {config.starts} training starts of {t.name}", args.quiet
        ):
            starts = t.draw(seeds)
            if config.choose_on == "validation":
                held_aside = validation_seeds(args.seed, config.validation)
                validation = t.draw(held_aside)
        chosen_on = config.choose_on
        if not args.quiet:
            each = "fresh each iteration" if config.fresh_starts else "fixed"
            print(
                f"control {config.label} on {t.name}: {config.num_particles} "
                f"particles x {config.starts} starts ({each}), {horizon} control "
                "steps each, "
                f"{spec.num_joints} joints x {spec.neurons_per_joint} neurons, for at "
                f"most {config.minutes:g} min (the first iteration compiles)",
                file=sys.stderr,
            )

        said = {"best": None, "at": 0.0}

        def progress(iteration, best, elapsed):
            """A line when the best improves, or every 30 s."""
            if args.quiet:
                return
            if best != said["best"] or elapsed - said["at"] >= 30:
                print(
                    f"control {iteration}: best mean return {-best:.1f} over the "
                    f"{chosen_on} starts ({elapsed / 60:.1f} of {config.minutes:g} "
                    "min)",
                    file=sys.stderr,
                )
                said.update(best=best, at=elapsed)

        params, gains = _warm_start(args.init, spec, t.robot)
        res = train_control(
            jax.random.key(args.seed), t.robot, spec, t.reward, starts, config,
            params=params, gains=gains, callback=progress,
            draw=lambda i: t.draw(training_seeds(args.seed, config.starts, i)),
            validation=validation,
        )  # fmt: skip
        with console.step(f"scoring on {args.episodes} held-out episodes", args.quiet):
            held_out = t.score(spec, res.params, res.gains, horizon)
        path = os.path.join(out, "controller.npz")
        info = {
            **t.record,
            "method": config.label,
            "train_return": res.train_return,
            "chosen_on": chosen_on,
            "iterations": res.iterations,
            "restarts": res.restarts,
            "wall_time_s": res.wall_time,
            "history": res.history.tolist(),
            "config": dataclasses.asdict(config),
            "spec": dataclasses.asdict(spec),
            "mapping": t.mapping,
            "training_seeds": [int(s) for s in seeds],  # the first iteration's
            "validation_seeds": [int(s) for s in held_aside],
            "init": args.init,
            "evaluation": held_out,
        }
        save_controller(path, res.params, res.gains, spec=spec, mapping=t.mapping)
        write.write_json(os.path.join(out, "controller.json"), info)
        print(
            f"{t.name}: mean return {held_out['mean']:.1f} (std "
            f"{held_out['std']:.1f}, min {held_out['min']:.1f}) over "
            f"{args.episodes} held-out episodes ({held_out['protocol']} starts); "
            f"{res.train_return:.1f} on the {chosen_on} starts after "
            f"{res.iterations} iterations"
        )
        print(f"wrote {path} and controller.json")
    return 0


def evaluate(args: argparse.Namespace) -> int:
    """``onn-jax evaluate``: a controller's return in dm_control's own episodes."""
    from onn_jax._src.sim.controller import (
        load_controller,
        load_spec,
        load_stored_mapping,
    )
    from onn_jax._src.sim.suite import evaluate, full_name, walker_spec
    from onn_jax._src.sim.tasks import split_name

    name = full_name(args.suite)
    domain, _ = split_name(name)
    if not os.path.exists(args.params):
        raise ValueError(f"--params: no such file {args.params}")
    params, gains = load_controller(args.params)
    spec = load_spec(args.params)
    if spec is None:
        if domain != "walker":
            raise ValueError(
                f"--params {args.params} holds no network spec: give a controller "
                "written by onn-jax control"
            )
        spec = walker_spec(params.w.shape[-1])
    with console.step(
        f"{args.episodes} {args.protocol} episodes of {name} in dm_control", args.quiet
    ):
        summary = evaluate(
            spec, params, gains, task=name, protocol=args.protocol,
            episodes=args.episodes, seed=args.seed,
            mapping=load_stored_mapping(args.params),
        ).summary()  # fmt: skip
    with write.output_directory(args.out) as out:
        path = os.path.join(out, "evaluation.json")
        write.write_json(path, {**summary, "params": args.params, "seed": args.seed})
    print(
        f"{name} ({args.protocol} starts): mean return {summary['mean']:.1f}, std "
        f"{summary['std']:.1f}, min {summary['min']:.1f} over {args.episodes} episodes"
    )
    print(f"wrote {path}")
    return 0
