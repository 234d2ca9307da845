"""``settle(scene, rng)``: drop the scene's objects onto their supports with MuJoCo, keep the
ones that end at rest on a support surface, record the others.

Reading top to bottom: build the model (:mod:`hiss_gen.physics.model`), give every object a
small random spin from ``rng``, step until every body sleeps (``d.ntree_awake == 0``) or
``max_time``, judge each object on its true mesh, and (when a removed object touched a kept
one) settle the kept ones once more without it. Deterministic: same scene + rng state + config
gives bit-identical poses, in any process.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hiss_gen.physics.config import SettleConfig
from hiss_gen.physics.measure import supports_under
from hiss_gen.physics.model import build_model
from hiss_gen.spec import DroppedObject, Pose


@dataclass(frozen=True)
class SettleReport:
    """What ``settle`` did. Times in seconds; ``cpu_s``/``wall_s`` cover the whole call,
    ``collision_s`` (CPU) the collision pieces (decompositions and cache reads), ``sim_s`` (CPU)
    the MuJoCo steps."""

    kept: tuple[str, ...]
    dropped: tuple  # of hiss_gen.spec.DroppedObject
    sim_time: float
    steps: int
    passes: int
    asleep: bool
    wall_s: float
    cpu_s: float
    collision_s: float
    sim_s: float
    geoms: int
    gaps: dict = field(default_factory=dict)
    """{kept name: lowest point minus support top (m)}."""
    final_poses: dict = field(default_factory=dict)
    """{name: Pose} where every simulated object ended (dropped ones too; for inspection)."""
    speeds: dict = field(default_factory=dict)
    """{kept name: (linear m/s, angular rad/s)} at the end."""

    def to_dict(self) -> dict:
        """JSON-able dict (dropped objects as dicts)."""
        d = {k: getattr(self, k) for k in self.__dataclass_fields__}
        d["dropped"] = [x.model_dump() for x in self.dropped]
        d["kept"] = list(self.kept)
        d["final_poses"] = {k: p.model_dump() for k, p in self.final_poses.items()}
        return d


def settle(scene, rng: np.random.Generator, config: SettleConfig | None = None):
    """Simulate ``scene``'s objects falling onto their supports until they rest.

    scene : a composed Scene (objects posed a little above their SupportSurface).
    rng : draws each object's initial spin (``config.initial_spin``), in object order.
    Returns (new Scene with rest poses, the objects' masses and the supports they rest on,
    ``settled=True``, dropped objects appended to ``scene.dropped``; SettleReport).
    Objects are removed (and recorded as DroppedObject with a reason) when their centre of
    mass is over no support surface, their lowest point ends more than ``max_below`` under it or
    more than ``rest_gap`` above it (resting on another object), they are still moving, or their
    collision shapes interpenetrate a kept object's by more than ``max_penetration``. When a
    removed object was near a kept one, the kept ones are settled again without it (at most
    ``max_passes`` passes).
    """

    config = config or SettleConfig()
    t_wall, t_cpu = time.perf_counter(), time.process_time()
    spin = _draw_spin(len(scene.objects), rng, config.initial_spin)

    objects = list(scene.objects)
    bodies: dict = {}
    dropped: list = []  # (object, reason)
    final_poses: dict = {}
    collision_s = sim_time = sim_s = 0.0
    steps = passes = geoms = 0
    asleep = False
    while True:
        built = build_model(scene, config, objects=objects, bodies=bodies)
        bodies.update({b.name: b for b in built.objects})
        collision_s += built.collision_s
        state, (t_sim, n_steps, cpu_sim, asleep) = _run(
            built, scene, config, spin if passes == 0 else None
        )
        passes += 1
        geoms = max(geoms, int(built.model.ngeom))
        sim_time, steps, sim_s = sim_time + t_sim, steps + n_steps, sim_s + cpu_sim
        verdicts = _judge(scene, objects, state, bodies, config)
        for (i, j), depth in _deep_contacts(built, state, config.max_penetration):
            if verdicts[i][0] is not None and verdicts[j][0] is not None:
                verdicts[j] = (None, f"interpenetrates {objects[i].name} by {depth * 1000:.1f} mm")
        for o, st in zip(objects, state):
            final_poses[o.name] = _pose(st[0], st[1], Pose)
        gone = [(o, v[1]) for o, v in zip(objects, verdicts) if v[0] is None]
        dropped += gone
        again = (
            gone
            and config.resettle
            and passes < config.max_passes
            and _touches_kept(objects, verdicts, state, bodies)
        )
        if not again:
            break
        objects = [
            o.model_copy(update={"pose": final_poses[o.name]})
            for o, v in zip(objects, verdicts)
            if v[0] is not None
        ]
        spin = None

    kept_objs, gaps, speeds = [], {}, {}
    for obj, (sup, gap), st in zip(objects, verdicts, state):
        if sup is None:
            continue
        speeds[obj.name] = (float(np.linalg.norm(st[2])), float(np.linalg.norm(st[3])))
        kept_objs.append(
            obj.model_copy(
                update={
                    "pose": final_poses[obj.name],
                    "mass": float(bodies[obj.name].mass),
                    "support": sup,
                }
            )
        )
        gaps[obj.name] = float(gap)
    drops = tuple(DroppedObject(name=o.name, family=o.family, reason=r) for o, r in dropped)
    out = scene.model_copy(
        update={
            "objects": tuple(kept_objs),
            "dropped": tuple(scene.dropped) + drops,
            "settled": True,
        }
    )
    report = SettleReport(
        kept=tuple(o.name for o in kept_objs),
        dropped=drops,
        sim_time=float(sim_time),
        steps=int(steps),
        passes=passes,
        asleep=bool(asleep),
        wall_s=time.perf_counter() - t_wall,
        cpu_s=time.process_time() - t_cpu,
        collision_s=float(collision_s),
        sim_s=float(sim_s),
        geoms=geoms,
        gaps=gaps,
        final_poses=final_poses,
        speeds=speeds,
    )
    return out, report


def _draw_spin(n: int, rng: np.random.Generator, magnitude: float) -> np.ndarray:
    """(n, 3) angular velocities (rad/s, body frame): random axis, |w| uniform in [0, magnitude]."""
    axis = rng.normal(size=(n, 3))
    axis /= np.maximum(np.linalg.norm(axis, axis=1, keepdims=True), 1e-12)
    return axis * rng.uniform(0.0, magnitude, size=(n, 1))


def _run(built, scene, config: SettleConfig, spin: np.ndarray | None):
    """Step the model until every tree still in play sleeps (after ``min_time``) or
    ``max_time``. Objects that fall ``retire_below`` under the lowest support top are retired:
    their contacts are switched off and they no longer count (they can reach no support).

    Returns (per object (pos (3,), quat (4,), linear vel (3,), angular vel (3,)) at the end,
    or where it was retired; (sim time s, steps, CPU s, all in play asleep))."""
    import mujoco

    m = built.model
    d = mujoco.MjData(m)
    n = len(built.objects)
    if spin is not None:
        for i in range(n):
            d.qvel[6 * i + 3 : 6 * i + 6] = spin[i]
    mujoco.mj_forward(m, d)
    floor = min((s.center[2] for s in scene.supports), default=-np.inf) - config.retire_below
    trees = m.body_treeid[1 : n + 1]
    active = np.ones(n, dtype=bool)
    frozen: dict[int, tuple] = {}
    t0 = time.process_time()
    steps = 0
    asleep = False
    while d.time < config.max_time - 1e-12:
        mujoco.mj_step(m, d, nstep=config.check_every)
        steps += config.check_every
        for i in np.flatnonzero(active & (d.xipos[1 : n + 1, 2] < floor)):
            frozen[i] = _body_state(d, i)
            active[i] = False
            g = m.body_geomadr[i + 1]
            m.geom_contype[g : g + m.body_geomnum[i + 1]] = 0
            m.geom_conaffinity[g : g + m.body_geomnum[i + 1]] = 0
        if d.time >= config.min_time and not d.tree_awake[trees[active]].any():
            asleep = True
            break
    sim_s = time.process_time() - t0
    state = [frozen[i] if i in frozen else _body_state(d, i) for i in range(n)]
    return state, (float(d.time), steps, sim_s, asleep)


def _body_state(d, i: int):
    q = d.qpos[7 * i : 7 * i + 7]
    v = d.qvel[6 * i : 6 * i + 6]
    return (q[:3].copy(), q[3:].copy(), v[:3].copy(), v[3:].copy())


def _deep_contacts(built, state, limit: float) -> list:
    """[((i, j), depth m)] object pairs (i < j, indices into ``built.objects``) whose collision
    pieces interpenetrate deeper than ``limit`` at the end state, deepest first. Contacts are
    recomputed from the final poses in fresh data (every tree awake)."""
    import mujoco

    m = built.model
    n = len(built.objects)
    d = mujoco.MjData(m)
    for i, (pos, quat, _, _) in enumerate(state):
        d.qpos[7 * i : 7 * i + 3] = pos
        d.qpos[7 * i + 3 : 7 * i + 7] = quat
    mujoco.mj_forward(m, d)
    deepest: dict = {}
    for k in range(d.ncon):
        c = d.contact[k]
        b1, b2 = m.geom_bodyid[c.geom1] - 1, m.geom_bodyid[c.geom2] - 1
        if b1 < 0 or b2 < 0 or b1 == b2 or b1 >= n or b2 >= n:
            continue
        depth = -(float(c.dist))
        if depth > limit:
            key = (min(b1, b2), max(b1, b2))
            deepest[key] = max(deepest.get(key, 0.0), depth)
    return sorted(deepest.items(), key=lambda kv: (-kv[1], kv[0]))


def _pose(pos, quat, Pose):
    q = np.asarray(quat, dtype=np.float64)
    q = q / np.linalg.norm(q)
    if q[0] < 0:  # q and -q are one rotation: keep w >= 0 so outputs compare equal
        q = -q
    return Pose(position=tuple(float(x) for x in pos), quat=tuple(float(x) for x in q))


def _rotation(quat) -> np.ndarray:
    """(3, 3) rotation matrix of a w, x, y, z quaternion (normalised first)."""
    w, x, y, z = np.asarray(quat, dtype=np.float64) / np.linalg.norm(quat)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _world_mesh_stats(body, pos, quat):
    """(lowest z of the true mesh, centre of mass (3,)) in the world for a body pose."""
    r = _rotation(quat)
    lowest = float((np.asarray(body.mesh.vertices) @ r[2]).min() + pos[2])
    com = r @ body.com + pos
    return lowest, com


def _judge(scene, objects, state, bodies, config: SettleConfig):
    """Per object (support name, gap m) when it rests on a support, else (None, reason)."""

    out = []
    for obj, (pos, quat, lin, ang) in zip(objects, state):
        body = bodies[obj.name]
        if not np.all(np.isfinite(pos)) or not np.all(np.isfinite(quat)):
            out.append((None, "simulation diverged"))
            continue
        lowest, com = _world_mesh_stats(body, pos, quat)
        cands = supports_under(scene.supports, com[:2], config.max_overhang)
        if not cands:
            out.append(
                (
                    None,
                    "fell off: centre of mass over no support surface "
                    f"(at x={com[0]:.3f}, y={com[1]:.3f}, z={lowest:.3f} m)",
                )
            )
            continue
        gaps = {s.name: lowest - s.center[2] for s in cands}
        ok = {n: g for n, g in gaps.items() if -config.max_below <= g <= config.rest_gap}
        if not ok:
            above = {n: g for n, g in gaps.items() if g > config.rest_gap}
            if above:
                n, g = min(above.items(), key=lambda kv: kv[1])
                out.append(
                    (
                        None,
                        f"not resting on a support surface: lowest point {g * 1000:.1f} mm "
                        f"above {n} (on another object)",
                    )
                )
            else:
                n, g = max(gaps.items(), key=lambda kv: kv[1])
                out.append((None, f"fell off: lowest point {-g * 1000:.1f} mm below {n}"))
            continue
        speed, spin = float(np.linalg.norm(lin)), float(np.linalg.norm(ang))
        if speed > config.rest_speed or spin > config.rest_speed / 0.05:
            out.append((None, f"still moving after settling ({speed:.3f} m/s, {spin:.3f} rad/s)"))
            continue
        # Prefer the object's own support when it qualifies, else the closest top.
        name = obj.support if obj.support in ok else min(ok, key=lambda n: abs(ok[n]))
        out.append((name, ok[name]))
    return out


def _touches_kept(objects, verdicts, state, bodies, pad: float = 0.005) -> bool:
    """Whether a dropped object's world bounding box comes within ``pad`` m of a kept one's."""
    boxes = []
    for obj, (pos, quat, _, _) in zip(objects, state):
        v = np.asarray(bodies[obj.name].mesh.vertices)
        r = _rotation(quat)
        p = v @ r.T + pos
        boxes.append((p.min(axis=0), p.max(axis=0)))
    kept = [i for i, v in enumerate(verdicts) if v[0] is not None]
    gone = [i for i, v in enumerate(verdicts) if v[0] is None]
    for i in gone:
        for j in kept:
            if (boxes[i][0] <= boxes[j][1] + pad).all() and (
                boxes[j][0] <= boxes[i][1] + pad
            ).all():
                return True
    return False
