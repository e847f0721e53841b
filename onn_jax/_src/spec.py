"""The static description of a network: joints, neurons, coupling graph, constants.

A :class:`NetworkSpec` fixes ``J`` joints of ``N`` O-neurons each, the intra- and
inter-joint coupling edges (Fig. 4-8; each a forest, so every follower has one
leader), the Euler step ``dt`` and the constants of Eq. 1-3 and 7 (``T1``, ``T2``,
``M1``, ``kappa``) and the frequency cap ``v1_max`` that keeps Eq. 2's Euler step
stable (``T2 v1_max^2 dt < 1``). It is hashable and static under ``jax.jit``.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np

BIPED_JOINTS = (
    "left_hip_pitch",
    "left_knee_pitch",
    "left_ankle_pitch",
    "right_hip_pitch",
    "right_knee_pitch",
    "right_ankle_pitch",
)

# Below this |v1| (rad/s) a leader has no rhythm to set a phase relation by; the ratio
# v1_j / v1_i is then taken with |v1_i| = MIN_FREQ so that nothing turns into inf/NaN.
MIN_FREQ = 1e-3


def _as_edges(edges, name: str) -> tuple[tuple[int, int], ...]:
    try:
        out = tuple((int(i), int(j)) for i, j in edges)
    except (TypeError, ValueError) as err:
        raise ValueError(
            f"{name} must be a sequence of (leader, follower) integer pairs, "
            f"got {edges!r}"
        ) from err
    return out


def _check_forest(edges, num_nodes: int, name: str, what: str) -> None:
    """Edges leader -> follower must form a forest: in range, <= 1 leader, no cycle."""
    leader_of: dict[int, int] = {}
    for i, j in edges:
        if not (0 <= i < num_nodes and 0 <= j < num_nodes):
            raise ValueError(
                f"{name}: edge ({i}, {j}) is out of range; {what} indices must be in "
                f"[0, {num_nodes})"
            )
        if i == j:
            raise ValueError(f"{name}: edge ({i}, {j}) couples {what} {i} to itself")
        if j in leader_of:
            raise ValueError(
                f"{name}: {what} {j} has two leaders ({leader_of[j]} and {i}); each "
                "follower takes its phase from exactly one leader"
            )
        leader_of[j] = i
    for start in range(num_nodes):
        seen, node = {start}, start
        while node in leader_of:
            node = leader_of[node]
            if node in seen:
                raise ValueError(
                    f"{name}: the coupling graph has a cycle through {node}"
                )
            seen.add(node)


@dataclasses.dataclass(frozen=True)
class NetworkSpec:
    """Static, hashable description of an oscillatory network (a jit static argument).

    Attributes:
      num_joints: ``J``, number of outputs (one-dimensional networks, Fig. 7).
      neurons_per_joint: ``N``, O-neurons per joint (Fig. 6).
      intra_edges: ``(leader, follower)`` neuron indices inside every joint; neuron 0 is
      the
        joint's leader and never follows. ``None`` couples every neuron to neuron 0.
      inter_edges: ``(leader_joint, follower_joint)`` pairs coupling joint leaders
        (Fig. 7-8); edge ``e`` carries the trained difference ``d[e]``.
      dt: Euler time step (s).
      T1, T2: timing constants of Eq. 1-2 (1/s and s/rad^2).
      M1: limiter bound of Eq. 7 (the output's unit, rad for joint angles).
      kappa: coupling strength in ``[0, 1]`` per step; 1 is a hard phase lock, 0 no
      coupling. v1_max: largest ``|v1|`` (rad/s) the network accepts; Euler needs
        ``T2 v1_max^2 dt < 1``.
      joint_names: optional names of the ``J`` outputs.
    """

    num_joints: int = 1
    neurons_per_joint: int = 3
    intra_edges: tuple[tuple[int, int], ...] | None = None
    inter_edges: tuple[tuple[int, int], ...] = ()
    dt: float = 0.01
    T1: float = 5.0
    T2: float = 0.2
    M1: float = math.pi
    kappa: float = 0.5
    v1_max: float = 20.0
    joint_names: tuple[str, ...] = ()

    def __post_init__(self):
        set_ = functools.partial(object.__setattr__, self)
        for name in ("num_joints", "neurons_per_joint"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or value < 1:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
            set_(name, int(value))
        n, jn = self.neurons_per_joint, self.num_joints
        intra = self.intra_edges
        intra = tuple((0, k) for k in range(1, n)) if intra is None else intra
        set_("intra_edges", _as_edges(intra, "intra_edges"))
        set_("inter_edges", _as_edges(self.inter_edges, "inter_edges"))
        set_("joint_names", tuple(str(s) for s in self.joint_names))
        for name in ("dt", "T1", "T2", "M1", "kappa", "v1_max"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"{name} must be finite, got {value}")
            set_(name, value)
        if self.dt <= 0:
            raise ValueError(f"dt must be positive, got {self.dt}")
        if self.M1 <= 0 or self.v1_max <= 0:
            raise ValueError(
                f"M1 and v1_max must be positive, got {self.M1}, {self.v1_max}"
            )
        if self.T1 < 0 or self.T2 < 0:
            raise ValueError(f"T1 and T2 must be >= 0, got {self.T1}, {self.T2}")
        if self.T1 * self.dt >= 1:
            raise ValueError(
                "Euler step of Eq. 1 is unstable: "
                f"T1 dt = {self.T1 * self.dt:g} must be < 1"
            )
        if self.T2 * self.v1_max**2 * self.dt >= 1:
            raise ValueError(
                "Euler step of Eq. 2 is unstable: T2 v1_max^2 dt = "
                f"{self.T2 * self.v1_max**2 * self.dt:g} must be < 1 "
                "(lower T2, dt or v1_max)"
            )
        if not 0 <= self.kappa <= 1:
            raise ValueError(f"kappa must be in [0, 1], got {self.kappa}")
        _check_forest(self.intra_edges, n, "intra_edges", "neuron")
        if any(j == 0 for _, j in self.intra_edges):
            raise ValueError(
                "intra_edges: neuron 0 is the joint's leader and cannot follow"
            )
        _check_forest(self.inter_edges, jn, "inter_edges", "joint")
        if self.joint_names and len(self.joint_names) != jn:
            raise ValueError(
                f"joint_names has {len(self.joint_names)} names for {jn} joints"
            )

    # -- presets
    # -------------------------------------------------------------------------
    @classmethod
    def single_joint(cls, neurons: int = 3, **kwargs) -> NetworkSpec:
        """Fig. 6: one output, ``neurons`` O-neurons all following neuron 0."""
        return cls(num_joints=1, neurons_per_joint=neurons, **kwargs)

    @classmethod
    def biped(cls, neurons_per_joint: int = 3, **kwargs) -> NetworkSpec:
        """Fig. 8: six pitch joints (:data:`BIPED_JOINTS`), each right joint
        following the same joint of the left leg (hip-hip, knee-knee, ankle-ankle)."""
        return cls(
            num_joints=6,
            neurons_per_joint=neurons_per_joint,
            inter_edges=((0, 3), (1, 4), (2, 5)),
            joint_names=BIPED_JOINTS,
            **kwargs,
        )

    @classmethod
    def biped_master(cls, neurons_per_joint: int = 3, **kwargs) -> NetworkSpec:
        """Six pitch joints whose leaders all follow the left hip, so a phase reset of
        the left hip reaches every joint."""
        return cls(
            num_joints=6,
            neurons_per_joint=neurons_per_joint,
            inter_edges=tuple((0, j) for j in range(1, 6)),
            joint_names=BIPED_JOINTS,
            **kwargs,
        )

    # -- derived sizes and static index tables
    # ---------------------------------------------
    @property
    def num_edges(self) -> int:
        """``E``, the number of inter-joint edges (trained differences ``d``)."""
        return len(self.inter_edges)

    @property
    def num_neurons(self) -> int:
        return self.num_joints * self.neurons_per_joint

    @property
    def num_params(self) -> int:
        """Length of the flat parameter vector: ``J (3 N + 1) + E``."""
        return self.num_joints * (3 * self.neurons_per_joint + 1) + self.num_edges

    def coupling_tables(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat neuron index ``j N + k`` of each neuron's leader (itself if none), and a
        mask of the neurons that follow someone. Both shape ``(J N,)``."""
        n = self.neurons_per_joint
        leader = np.arange(self.num_neurons)
        for j in range(self.num_joints):
            for lead, follow in self.intra_edges:
                leader[j * n + follow] = j * n + lead
        for lead_joint, follow_joint in self.inter_edges:
            leader[follow_joint * n] = lead_joint * n
        return leader, leader != np.arange(self.num_neurons)

    def incoming_edge(self) -> tuple[int, ...]:
        """Index of the inter-joint edge into each joint, or -1 for a root joint."""
        out = [-1] * self.num_joints
        for e, (_, j) in enumerate(self.inter_edges):
            out[j] = e
        return tuple(out)

    def joint_order(self) -> tuple[tuple[int, int, int], ...]:
        """Inter-joint edges ``(edge, leader, follower)`` ordered leaders first."""
        order, done = [], {j for j in range(self.num_joints)}
        done -= {f for _, f in self.inter_edges}
        pending = list(enumerate(self.inter_edges))
        while pending:
            ready = [(e, i, j) for e, (i, j) in pending if i in done]
            for e, i, j in ready:
                order.append((e, i, j))
                done.add(j)
            pending = [(e, (i, j)) for e, (i, j) in pending if j not in done]
        return tuple(order)
