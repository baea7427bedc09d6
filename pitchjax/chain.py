"""Forward dynamics of a tree of hinge joints, written out so that XLA fuses it.

What ``pitchjax.sim``'s MJX stages (kinematics, com_pos, crb, factor_m, com_vel,
rne and the solve) compute for this model, from the same MJCF, as one
expression of scalar arithmetic: a vector is a tuple of three scalars, a
rotation a tuple of three rows, and the model's constants are Python floats, so
that a product with a zero of the MJCF (most of a joint axis, most of a body's
offset) is left out when the function is traced.  Under ``vmap`` every scalar
becomes a batch-long array and the whole evaluation is elementwise, which XLA
fuses into loops over the batch (docs/speed.md says how many): MJX's
generic tree code is tens of small kernels per evaluation, and on a GPU their
launches, one after another, are what a small batch's rollout costs
(``benchmarks/results/step_profile_gpu_b100.md``).

The algorithm, in world coordinates (Featherstone, *Rigid Body Dynamics
Algorithms*, 2008, ch. 2 and 5):

* each hinge's motion is the spatial vector ``S = (s, a x s)`` (axis ``s``
  through anchor ``a``, velocity referred to the world origin), each body's
  velocity the sum of its ancestors' ``S qdot``, and its acceleration at
  ``qddot = 0``, with the base accelerating at ``-gravity``, the sum of
  ``V x S qdot``;
* the bias torque is ``sum_b S_j . F_b`` over the bodies below each joint, with
  ``F_b`` the force and moment that body needs for that acceleration;
* the mass matrix is ``sum_b m J_v^T J_v + J_w^T I J_w`` (plus the armature), and
  ``qacc`` comes from its Cholesky factors, unrolled.

``tests/test_chain.py`` checks it against ``mujoco.mj_forward`` and MJX.
"""

import math
from typing import NamedTuple

import jax.numpy as jnp
import mujoco
import numpy as np

# Zero and one of the model's constants are Python floats, folded at trace time.


def _is_zero(a) -> bool:
  return isinstance(a, float) and a == 0.0


def _mul(a, b):
  if _is_zero(a) or _is_zero(b):
    return 0.0
  if isinstance(a, float) and a == 1.0:
    return b
  if isinstance(b, float) and b == 1.0:
    return a
  return a * b


def _add(*terms):
  terms = [t for t in terms if not _is_zero(t)]
  if not terms:
    return 0.0
  out = terms[0]
  for t in terms[1:]:
    out = out + t
  return out


def _neg(a):
  return -a if not isinstance(a, float) else (0.0 if a == 0.0 else -a)


def _vadd(*vs):
  return tuple(_add(*c) for c in zip(*vs, strict=True))


def _vsub(a, b):
  return tuple(_add(x, _neg(y)) for x, y in zip(a, b, strict=True))


def _scale(v, k):
  return tuple(_mul(x, k) for x in v)


def _dot(a, b):
  return _add(*(_mul(x, y) for x, y in zip(a, b, strict=True)))


def _cross(a, b):
  return (
    _add(_mul(a[1], b[2]), _neg(_mul(a[2], b[1]))),
    _add(_mul(a[2], b[0]), _neg(_mul(a[0], b[2]))),
    _add(_mul(a[0], b[1]), _neg(_mul(a[1], b[0]))),
  )


def _matvec(r, v):
  return tuple(_dot(row, v) for row in r)


def _matmul(a, b):
  cols = tuple(zip(*b, strict=True))
  return tuple(tuple(_dot(row, col) for col in cols) for row in a)


def _transpose(r):
  return tuple(zip(*r, strict=True))


def _const(a) -> tuple:
  """A numpy vector or matrix as nested tuples of Python floats."""
  a = np.asarray(a, dtype=float)
  return tuple(_const(row) for row in a) if a.ndim > 1 else tuple(float(x) for x in a)


def _hinge(axis, angle):
  """Rotation by ``angle`` about the unit ``axis`` (constants), Rodrigues' formula."""
  c, s = jnp.cos(angle), jnp.sin(angle)
  k = _const(np.cross(np.eye(3), axis))  # k @ v = axis x v
  k2 = _const(np.outer(axis, axis) - np.eye(3))  # k @ k
  eye = _const(np.eye(3))
  return tuple(tuple(_add(eye[i][j], _mul(k[i][j], s), _mul(k2[i][j], 1 - c)) for j in range(3)) for i in range(3))


class Tree(NamedTuple):
  """The MJCF's bodies and hinges as Python floats (static: a rollout closes over it), or after ``scaled`` some
  of them traced scalars.

  Bodies are in MuJoCo's order (world first, parents before children); each
  hinge is ``(body, dof, axis, pos, qpos0)`` in the body's frame.
  """

  parent: tuple
  pos: tuple
  rot: tuple
  mass: tuple
  com: tuple
  inertia: tuple
  hinges: tuple
  armature: tuple
  gravity: tuple
  site_body: int
  site_pos: tuple


def tree(m: mujoco.MjModel, site: int) -> Tree:
  """The tree of ``m`` (hinge joints only), with ``site`` the point whose motion is wanted.

  Raises:
    ValueError: a joint that is not a hinge.
  """
  if np.any(m.jnt_type != mujoco.mjtJoint.mjJNT_HINGE):
    raise ValueError("pitchjax.chain handles hinge joints only")

  def rot(quat):
    r = np.zeros(9)
    mujoco.mju_quat2Mat(r, np.asarray(quat, dtype=float))
    return r.reshape(3, 3)

  inertia = []
  for b in range(m.nbody):
    r = rot(m.body_iquat[b])
    inertia.append(_const(r @ np.diag(m.body_inertia[b]) @ r.T))
  hinges = tuple(
    (int(body), int(dof), _const(axis), _const(pos), float(m.qpos0[adr]))
    for body, dof, axis, pos, adr in zip(m.jnt_bodyid, m.jnt_dofadr, m.jnt_axis, m.jnt_pos, m.jnt_qposadr, strict=True)
  )
  return Tree(
    parent=tuple(int(p) for p in m.body_parentid),
    pos=tuple(_const(p) for p in m.body_pos),
    rot=tuple(_const(rot(q)) for q in m.body_quat),
    mass=tuple(float(x) for x in m.body_mass),
    com=tuple(_const(p) for p in m.body_ipos),
    inertia=tuple(inertia),
    hinges=hinges,
    armature=tuple(float(x) for x in m.dof_armature),
    gravity=_const(m.opt.gravity),
    site_body=int(m.site_bodyid[site]),
    site_pos=_const(m.site_pos[site]),
  )


def scaled(tr: Tree, factors) -> Tree:
  """``tr`` with each body's values multiplied by its factors (``pitchjax.model``'s per-body factors: ``pos``, a
  3-tuple for its offset in its parent; ``frame``, for every position in its own frame; ``mass``; ``inertia``).

  A factor may be a traced scalar; a constant that is zero stays the Python
  float 0.0, so the traced dynamics drop the same terms as ``tr``'s.
  """
  pos = tuple(tuple(map(_mul, p, f.pos)) for p, f in zip(tr.pos, factors, strict=True))
  com = tuple(_scale(c, f.frame) for c, f in zip(tr.com, factors, strict=True))
  mass = tuple(_mul(m, f.mass) for m, f in zip(tr.mass, factors, strict=True))
  inertia = tuple(tuple(_scale(row, f.inertia) for row in i) for i, f in zip(tr.inertia, factors, strict=True))
  hinges = tuple((b, dof, axis, _scale(jpos, factors[b].frame), ref) for b, dof, axis, jpos, ref in tr.hinges)
  site_pos = _scale(tr.site_pos, factors[tr.site_body].frame)
  return tr._replace(pos=pos, com=com, mass=mass, inertia=inertia, hinges=hinges, site_pos=site_pos)


def _motion(tr: Tree, q, qdot, with_acceleration: bool):
  """Each body's frame, velocity and bias acceleration, and each hinge's motion vector.

  Returns, per body: rotation, origin, angular velocity, velocity of the point
  at the world origin, and (if wanted) the two parts of the spatial acceleration
  at ``qddot = 0`` with the base at ``-gravity``; per dof, ``(s, a x s)``; per
  body with hinges, its load frame (the one its hinges turn it to, the last
  excepted where it has several) and its first hinge's anchor (where ``loads``
  reports the body's load).
  """
  zero = (0.0, 0.0, 0.0)
  eye = _const(np.eye(3))
  rot, org, w, v = [eye], [zero], [zero], [zero]
  dw, dv = [zero], [tuple(-g for g in tr.gravity)]
  motion = [None] * len(tr.armature)
  load_frame = {}
  for b in range(1, len(tr.parent)):
    p = tr.parent[b]
    rb, ob = _matmul(rot[p], tr.rot[b]), _vadd(org[p], _matvec(rot[p], tr.pos[b]))
    wb, vb, dwb, dvb = w[p], v[p], dw[p], dv[p]
    hinges = [h for h in tr.hinges if h[0] == b]
    for k, (_, dof, axis, jpos, ref) in enumerate(hinges):
      anchor, s = _vadd(ob, _matvec(rb, jpos)), _matvec(rb, axis)
      u = _cross(anchor, s)
      motion[dof] = (s, u)
      qd = qdot[dof]
      if with_acceleration:
        dwb = _vadd(dwb, _scale(_cross(wb, s), qd))
        dvb = _vadd(dvb, _scale(_vadd(_cross(wb, u), _cross(vb, s)), qd))
      wb, vb = _vadd(wb, _scale(s, qd)), _vadd(vb, _scale(u, qd))
      rb = _matmul(rb, _hinge(np.asarray(axis), q[dof] - ref))
      ob = _vsub(anchor, _matvec(rb, jpos))
      if k == 0:
        first_anchor = anchor
      if k == max(len(hinges) - 2, 0):
        load_frame[b] = (rb, first_anchor)
    rot.append(rb)
    org.append(ob)
    w.append(wb)
    v.append(vb)
    dw.append(dwb)
    dv.append(dvb)
  return rot, org, w, v, dw, dv, motion, load_frame


def _ancestors(tr: Tree, b: int) -> set:
  """The dofs that move body ``b``."""
  out = set()
  while b:
    out |= {dof for body, dof, *_ in tr.hinges if body == b}
    b = tr.parent[b]
  return out


def _point(rot, org, w, v, b, local):
  """World position and velocity of a point fixed in body ``b``."""
  x = _vadd(org[b], _matvec(rot[b], local))
  return x, _vadd(v[b], _cross(w[b], x))


def site_state(tr: Tree, q, qdot):
  """World position and velocity (3-tuples) of the tree's site at state ``(q, qdot)`` (sequences of nv scalars)."""
  rot, org, w, v, *_ = _motion(tr, q, qdot, with_acceleration=False)
  return _point(rot, org, w, v, tr.site_body, tr.site_pos)


def body_rotation(tr: Tree, q, body: int):
  """World rotation (3x3 nested tuples) of body ``body`` at angles ``q`` (a sequence of nv scalars)."""
  rot, *_ = _motion(tr, q, (0.0,) * len(tr.armature), with_acceleration=False)
  return rot[body]


def site_spin(tr: Tree, q, qdot):
  """World angular velocity (3-tuple) of the body that carries the tree's site, at state ``(q, qdot)``."""
  _, _, w, *_ = _motion(tr, q, qdot, with_acceleration=False)
  return w[tr.site_body]


def forward(tr: Tree, q, qdot, tau):
  """Joint accelerations.

  Args:
    tr: from ``tree``.
    q: the nv joint angles (rad), a sequence of scalars; an (nv,) array will do.
    qdot: the nv joint velocities (rad/s), likewise.
    tau: the nv applied joint torques (N m), ``qfrc_applied``, likewise.

  Returns:
    qacc, a tuple of nv (rad/s^2).
  """
  n = len(tr.armature)
  kinematics = _motion(tr, q, qdot, with_acceleration=True)
  motion = kinematics[6]
  mass = [[tr.armature[i] if i == j else 0.0 for j in range(n)] for i in range(n)]
  bias = [0.0] * n
  for b, (_, f, moment, jv, jw) in _body_terms(tr, kinematics).items():
    for j in jv:
      s = motion[j][0]
      bias[j] = _add(bias[j], _dot(s, moment), _dot(jv[j], f))
      for k in jv:
        if k <= j:
          mass[j][k] = _add(mass[j][k], _mul(tr.mass[b], _dot(jv[j], jv[k])), _dot(s, jw[k]))
  return tuple(_cholesky_solve(mass, _vsub(tau, bias)))


def loads(tr: Tree, q, qdot, qacc, bodies: tuple) -> tuple:
  """The load each of ``bodies`` takes from its parent, at state ``(q, qdot)`` accelerating at ``qacc``.

  A body's load is the force and moment that its parent exerts on it, with
  everything below it, at the anchor of its first hinge: what the joint's
  structure and its torque generators carry together (MuJoCo's ``cfrc_int``
  after ``mj_rnePostConstraint``, moved to that point).  By Newton and Euler
  for the subtree: ``F = sum m (a_c - g)`` and ``M = sum I dw + w x I w + (c -
  p) x m (a_c - g)`` over its bodies, ``p`` the anchor.  Both are expressed in
  the body's load frame: the one its hinges turn it to, the last excepted
  where it has several (that one is an axial spin: the humerus's), so a body
  of one hinge reads its own frame.  Inverse dynamics alone: no mass matrix, no solve.

  Args:
    tr: from ``tree``.
    q, qdot, qacc: the nv joint angles (rad), velocities (rad/s) and
      accelerations (rad/s^2), sequences of scalars or (nv,) arrays.
    bodies: body ids (static), each with at least one hinge.

  Returns:
    Per body, the 6-tuple ``(Fx, Fy, Fz, Mx, My, Mz)`` (N, N m).
  """
  kinematics = _motion(tr, q, qdot, with_acceleration=True)
  load_frame = kinematics[7]
  below = {b for body in bodies for b in range(1, len(tr.parent)) if body in _path(tr, b)}
  terms = _body_terms(tr, kinematics, below)
  out = []
  for body in bodies:
    frame, anchor = load_frame[body]
    force, moment = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    for b, (c, f, m, jv, jw) in terms.items():
      if body not in _path(tr, b):
        continue
      # The bias terms plus what the accelerations add: m J_v qacc and I J_w qacc.
      f = _vadd(f, *(_scale(jv[j], _mul(tr.mass[b], qacc[j])) for j in jv))
      m = _vadd(m, *(_scale(jw[j], qacc[j]) for j in jw))
      force = _vadd(force, f)
      moment = _vadd(moment, m, _cross(_vsub(c, anchor), f))
    frame_t = _transpose(frame)
    out.append(_matvec(frame_t, force) + _matvec(frame_t, moment))
  return tuple(out)


def _body_terms(tr: Tree, kinematics, bodies=None) -> dict:
  """Per body with mass (of ``bodies``, if given): its centre of mass ``c``, the force and moment (about ``c``) for
  the bias acceleration, and per dof that moves it the columns ``J_v`` of its centre's velocity and ``I J_w``."""
  rot, org, w, v, dw, dv, motion, _ = kinematics
  terms = {}
  for b in range(1, len(tr.parent)):
    if _is_zero(tr.mass[b]) or (bodies is not None and b not in bodies):
      continue
    dofs = sorted(_ancestors(tr, b))
    c, vc = _point(rot, org, w, v, b, tr.com[b])
    inertia = _matmul(_matmul(rot[b], tr.inertia[b]), _transpose(rot[b]))
    ac = _vadd(dv[b], _cross(dw[b], c), _cross(w[b], vc))
    f = _scale(ac, tr.mass[b])
    moment = _vadd(_matvec(inertia, dw[b]), _cross(w[b], _matvec(inertia, w[b])))
    jv = {j: _vadd(motion[j][1], _cross(motion[j][0], c)) for j in dofs}
    jw = {j: _matvec(inertia, motion[j][0]) for j in dofs}
    terms[b] = (c, f, moment, jv, jw)
  return terms


def _path(tr: Tree, b: int) -> set:
  """Body ``b`` and its ancestors."""
  out = {b}
  while b:
    b = tr.parent[b]
    out.add(b)
  return out


def _cholesky_solve(a, b):
  """``a^-1 b`` for a symmetric positive definite ``a`` given by its lower triangle (lists of scalars)."""
  n = len(b)
  low = [[0.0] * n for _ in range(n)]
  for j in range(n):
    d = _add(a[j][j], *(_neg(_mul(low[j][k], low[j][k])) for k in range(j)))
    low[j][j] = jnp.sqrt(d) if not isinstance(d, float) else math.sqrt(d)
    for i in range(j + 1, n):
      low[i][j] = _add(a[i][j], *(_neg(_mul(low[i][k], low[j][k])) for k in range(j))) / low[j][j]
  y = [None] * n
  for i in range(n):
    y[i] = _add(b[i], *(_neg(_mul(low[i][k], y[k])) for k in range(i))) / low[i][i]
  x = [None] * n
  for i in reversed(range(n)):
    x[i] = _add(y[i], *(_neg(_mul(low[k][i], x[k])) for k in range(i + 1, n))) / low[i][i]
  return x
