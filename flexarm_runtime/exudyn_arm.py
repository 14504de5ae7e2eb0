"""The arm of MODEL.md built in Exudyn (ANCF cable elements), for an independent check.

Exudyn (``pip install exudyn``, the ``fe`` extra) is a flexible multibody code
written apart from this project.  The arm is built from its geometrically exact
planar ANCF beam, ``ObjectANCFCable2D`` (Euler-Bernoulli bending, cubic Hermite
position field, nodes carry position and slope ``(x, y, x', y')``), in the inertial
frame of MODEL.md (X = Exudyn's x, pointing down, gravity along +x; Y = Exudyn's y):

- link i: ``elements`` cable elements of length ``Li / elements``, line mass
  ``rho_i``, bending stiffness ``EI_i`` and an axial stiffness
  ``axial_factor * EI_i / Li**2`` (MODEL.md's links are inextensible; with the
  default factor 1e6 the first four locked frequencies are within 6e-6 of their
  values at 1e8);
- joint 1: link 1's root node stays at the origin; **locked**, its slope vector is
  also fixed at ``(cos th1, sin th1)`` (the clamped joint);
- joint 2: link 2's root node stays at link 1's tip node; **locked**, its slope is
  link 1's tip slope turned by ``th2`` (``theta2`` is relative to link 1's TIP
  tangent).  Both are linear constraints on the node coordinates
  (``ObjectConnectorCoordinateVector`` against ground), so the locked joint also
  equates the (tiny, ~1e-7) axial strains on its two sides;
- bodies (MODEL.md's Bodies table): the motor ``m_h, J_h`` at link 1's tip, the
  payload ``m_p, J_p`` at link 2's tip and the hub ``J1`` at joint 1, each as a
  constant nodal mass matrix ``diag(m, m, J, J)`` on ``(x, y, x', y')``
  (``ObjectGenericODE2``): for a unit slope vector ``s = (cos a, sin a)``,
  ``|s'|^2 = a'^2``, so ``J |s'|^2 / 2`` is the body's rotary energy about the
  node, turning with the link's tangent there, as MODEL.md says;
- gravity ``g`` along +x on every mass (``LoadMassProportional`` on the cables,
  nodal loads ``m g`` on the bodies).

Unlike MODEL.md's assumed-mode model, Exudyn's beam is geometrically exact: it
carries foreshortening and therefore the geometric stiffness of the axial load
under gravity.
"""
from __future__ import annotations

import inspect
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from .params import ArmParams

__all__ = ["require_exudyn", "ExudynArm", "build_arm", "solve_static", "exudyn_frequencies",
           "exudyn_release", "DEFAULT_ELEMENTS", "DEFAULT_AXIAL_FACTOR"]

#: Cable elements per link (the first four frequencies change by < 1e-6 from 8 to 32).
DEFAULT_ELEMENTS = 16
#: Axial stiffness of the cables as a multiple of EI / L^2 (near-inextensible links).
DEFAULT_AXIAL_FACTOR = 1e6


def require_exudyn():
    """The ``exudyn`` module, or ImportError with one line saying how to get it."""
    try:
        import exudyn
        import exudyn.itemInterface  # noqa: F401
    except ImportError:
        raise ImportError("exudyn is not installed: pip install exudyn (or the flexarm[fe] "
                          "extra) to run the Exudyn finite-element check") from None
    return exudyn


@dataclass
class ExudynArm:
    """An assembled Exudyn model of the arm: system, node numbers of each link, settings."""

    sc: object
    mbs: object
    link1: list
    link2: list
    theta: tuple
    locked: bool
    gravity: bool
    elements: int

    def node_coordinates(self, node, coordinates=None) -> np.ndarray:
        """Current (x, y, x', y') of ``node`` (reference included)."""
        exu = require_exudyn()
        ref = np.asarray(self.mbs.GetNodeParameter(node, "referenceCoordinates"), float)
        q = self.mbs.GetNodeOutput(node, exu.OutputVariableType.Coordinates)
        return ref + np.asarray(q, float)

    def tip_deflections(self) -> np.ndarray:
        """(u_e1, u_e2) of MODEL.md in m for the current state (see :func:`_tip_deflections`)."""
        c = [self.node_coordinates(n) for n in (self.link1[0], self.link1[-1],
                                                  self.link2[0], self.link2[-1])]
        return _tip_deflections(*[x[None, :] for x in c])[:, 0]

    def check_joints(self, tol: float = 1e-9):
        """RuntimeError unless the current state satisfies the joint constraints."""
        r1, t1 = self.node_coordinates(self.link1[0]), self.node_coordinates(self.link1[-1])
        r2 = self.node_coordinates(self.link2[0])
        err = [np.abs(r1[:2]).max(), np.abs(t1[:2] - r2[:2]).max()]
        if self.locked:
            th1, th2 = self.theta
            err.append(np.abs(r1[2:] - [np.cos(th1), np.sin(th1)]).max())
            err.append(np.abs(r2[2:] - _rot(th2) @ t1[2:]).max())
        if max(err) > tol:
            raise RuntimeError(f"Exudyn joint constraints violated by {max(err):.3g} (this "
                               f"exudyn version may interpret ConnectorCoordinateVector differently)")


def _rot(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s], [s, c]])


def _tip_deflections(root1, tip1, root2, tip2) -> np.ndarray:
    """MODEL.md's u_ei = w_i(L_i): tip offset normal to link i's root tangent, (2, N) m.

    Each argument is (N, 4) node coordinates (x, y, x', y') over N samples.
    """
    out = []
    for root, tip in ((root1, tip1), (root2, tip2)):
        a = np.arctan2(root[:, 3], root[:, 2])
        d = tip[:, :2] - root[:, :2]
        out.append(-np.sin(a) * d[:, 0] + np.cos(a) * d[:, 1])
    return np.array(out)


def _cable(ii, **kw):
    """ObjectANCFCable2D with the parameter names of this exudyn version (renamed in 1.12)."""
    names = inspect.signature(ii.ObjectANCFCable2D.__init__).parameters
    if "massPerLength" not in names:
        kw = {("physics" + k[0].upper() + k[1:] if k != "nodeNumbers" else k): v
              for k, v in kw.items()}
    return ii.ObjectANCFCable2D(**kw)


@contextmanager
def _quiet(exu):
    """Exudyn's console output off (its warnings would break ``--json``); errors still raise."""
    cfg = getattr(exu, "config", None)
    if cfg is not None and hasattr(cfg, "printToConsole"):  # exudyn >= 1.13
        old, cfg.printToConsole = cfg.printToConsole, False
        try:
            yield
        finally:
            cfg.printToConsole = old
        return
    exu.SetWriteToConsole(False)
    try:
        yield
    finally:
        exu.SetWriteToConsole(True)


def _set_solver(ss, exu, sparse: bool, sensors_period: float | None = None):
    """Linear solver, no solution file, sensor period: the names of exudyn >= 1.13 or older."""
    kind = exu.LinearSolverType.EigenSparse if sparse else exu.LinearSolverType.EXUdense
    if hasattr(ss, "linearSolver") and hasattr(ss, "solution"):
        ss.linearSolver.solverType = kind
        ss.solution.file.write = False
        if sensors_period is not None:
            ss.solution.sensors.writePeriod = float(sensors_period)
    else:  # exudyn < 1.13
        ss.linearSolverType = kind
        ss.solutionSettings.writeSolutionToFile = False
        if sensors_period is not None:
            ss.solutionSettings.sensorsWritePeriod = float(sensors_period)


def build_arm(theta, p: ArmParams, elements: int = DEFAULT_ELEMENTS, locked: bool = True,
              gravity: bool = True, axial_factor: float = DEFAULT_AXIAL_FACTOR) -> ExudynArm:
    """Assemble the arm at joint angles ``theta = (th1, th2)`` rad, undeformed reference.

    ``locked``: both joints clamped at ``theta`` (else torque-free pins); ``gravity``:
    apply ``p.g`` along +X.  Sensors are not added here (see :func:`exudyn_release`).
    """
    exu = require_exudyn()
    ii = exu.itemInterface
    if int(elements) < 1:
        raise ValueError(f"elements must be >= 1 per link, got {elements}")
    th1, th2 = (float(t) for t in theta)
    g = float(p.g) if gravity else 0.0
    sc = exu.SystemContainer()
    mbs = sc.AddSystem()
    ground = mbs.AddMarker(ii.MarkerNodeCoordinates(
        nodeNumber=mbs.AddNode(ii.NodePointGround(referenceCoordinates=[0.0, 0.0, 0.0]))))

    def link(origin, angle, L, rho, EI):
        d = np.array([np.cos(angle), np.sin(angle)])
        nodes = [mbs.AddNode(ii.NodePoint2DSlope1(referenceCoordinates=[
            *(origin + d * L * j / elements), *d])) for j in range(elements + 1)]
        for j in range(elements):
            body = mbs.AddObject(_cable(ii, length=L / elements, massPerLength=rho,
                                        bendingStiffness=EI,
                                        axialStiffness=axial_factor * EI / L**2,
                                        nodeNumbers=[nodes[j], nodes[j + 1]]))
            if g:
                mbs.AddLoad(ii.LoadMassProportional(markerNumber=mbs.AddMarker(
                    ii.MarkerBodyMass(bodyNumber=body)), loadVector=[g, 0.0, 0.0]))
        return nodes

    n1 = link(np.zeros(2), th1, p.L1, p.rho1, p.EI1)
    n2 = link(p.L1 * np.array([np.cos(th1), np.sin(th1)]), th1 + th2, p.L2, p.rho2, p.EI2)

    def constrain(marker, X, offset):
        # X q + offset = 0 against the ground marker (marker coordinates include the reference)
        X = np.atleast_2d(X)
        mbs.AddObject(ii.ObjectConnectorCoordinateVector(
            markerNumbers=[marker, ground], scalingMarker0=X.tolist(),
            scalingMarker1=np.zeros((X.shape[0], 0)).tolist(), offset=list(offset)))

    rows = 4 if locked else 2
    root_ref = np.array([0.0, 0.0, np.cos(th1), np.sin(th1)])
    constrain(mbs.AddMarker(ii.MarkerNodeCoordinates(nodeNumber=n1[0])), np.eye(4)[:rows],
              -root_ref[:rows])
    # joint 2 on the 8 coordinates (link 1 tip, link 2 root): positions equal, slope turned
    span = mbs.AddObject(ii.ObjectGenericODE2(
        nodeNumbers=[n1[-1], n2[0]], massMatrix=np.zeros((8, 8)), stiffnessMatrix=np.zeros((8, 8)),
        dampingMatrix=np.zeros((8, 8)), forceVector=[0.0] * 8))
    X = np.zeros((4, 8))
    X[:2, :2], X[:2, 4:6] = np.eye(2), -np.eye(2)
    X[2:, 2:4], X[2:, 6:8] = _rot(th2), -np.eye(2)
    constrain(mbs.AddMarker(ii.MarkerObjectODE2Coordinates(objectNumber=span)), X[:rows],
              np.zeros(rows))
    for node, mass, inertia in ((n1[0], 0.0, p.J1), (n1[-1], p.m_h, p.J_h), (n2[-1], p.m_p, p.J_p)):
        if mass == 0.0 and inertia == 0.0:
            continue
        z4 = np.zeros((4, 4))
        mbs.AddObject(ii.ObjectGenericODE2(nodeNumbers=[node],
                                           massMatrix=np.diag([mass, mass, inertia, inertia]),
                                           stiffnessMatrix=z4, dampingMatrix=z4,
                                           forceVector=[0.0] * 4))
        if g and mass:
            mbs.AddLoad(ii.LoadCoordinate(markerNumber=mbs.AddMarker(
                ii.MarkerNodeCoordinate(nodeNumber=node, coordinate=0)), load=mass * g))
    mbs.Assemble()
    return ExudynArm(sc, mbs, n1, n2, (th1, th2), bool(locked), bool(gravity), int(elements))


def solve_static(arm: ExudynArm) -> np.ndarray:
    """Static equilibrium (Newton) from the reference; returns the ODE2 coordinates."""
    exu = require_exudyn()
    ss = exu.SimulationSettings()
    ss.staticSolver.verboseMode = 0
    ss.staticSolver.newton.relativeTolerance = 1e-10
    ss.staticSolver.newton.absoluteTolerance = 1e-8
    _set_solver(ss, exu, sparse=False)
    with _quiet(exu):
        arm.mbs.SolveStatic(ss)
    arm.check_joints()
    return np.asarray(arm.mbs.systemData.GetODE2Coordinates(), float)


def exudyn_frequencies(theta, p: ArmParams, elements: int = DEFAULT_ELEMENTS,
                       gravity: bool = True, count: int = 4,
                       axial_factor: float = DEFAULT_AXIAL_FACTOR) -> dict:
    """Locked-joint natural frequencies (rad/s) about the static state, and that state's tips.

    With ``gravity`` the static solution under g is computed first and copied to the
    initial state, about which Exudyn's ``ComputeODE2Eigenvalues`` linearises (its
    tangent stiffness then includes the geometric stiffness); without, the reference.
    Returns ``{"omega": (count,), "tip": (u_e1, u_e2) m}``.
    """
    exu = require_exudyn()
    arm = build_arm(theta, p, elements, locked=True, gravity=gravity, axial_factor=axial_factor)
    if gravity:
        q = solve_static(arm)
        arm.mbs.systemData.SetODE2Coordinates(q, configuration=exu.ConfigurationType.Initial)
    tip = arm.tip_deflections()
    lam, _ = arm.mbs.ComputeODE2Eigenvalues(exu.SimulationSettings(), useSparseSolver=False,
                                            numberOfEigenvalues=0, convert2Frequencies=False,
                                            useAbsoluteValues=True)
    omega = np.sqrt(np.sort(np.abs(np.asarray(lam, float))))
    omega = omega[omega > 1e-3]  # the projection's null directions, if any
    return {"omega": omega[:count], "tip": tip}


def exudyn_release(theta, p: ArmParams, t_end: float = 2.0, dt: float = 1e-4,
                   elements: int = DEFAULT_ELEMENTS, spectral_radius: float = 0.9,
                   sample: float = 1e-3, axial_factor: float = DEFAULT_AXIAL_FACTOR) -> dict:
    """Release from the gravity-loaded static state at ``theta`` with torque-free joints.

    The locked arm's static state under g is the initial state of the same arm with
    both joints pinned (no joint torque; gravity stays on); generalized-alpha with
    step ``dt`` (``spectral_radius`` < 1 damps only the ~1e5 rad/s axial modes:
    at 100 rad/s and dt = 1e-4 the numerical damping ratio is ~1e-4), sampled every
    ``sample`` s.  Returns ``{"t", "u_e1", "u_e2", "theta1", "a2"}`` (arrays, m and rad),
    ``a2`` being link 2's root tangent angle from +X.
    """
    exu = require_exudyn()
    ii = exu.itemInterface
    q0 = solve_static(build_arm(theta, p, elements, True, True, axial_factor))
    arm = build_arm(theta, p, elements, locked=False, gravity=True, axial_factor=axial_factor)
    nodes = (arm.link1[0], arm.link1[-1], arm.link2[0], arm.link2[-1])
    sensors = [arm.mbs.AddSensor(ii.SensorNode(nodeNumber=n, storeInternal=True,
                                               outputVariableType=exu.OutputVariableType.Coordinates))
               for n in nodes]
    arm.mbs.Assemble()
    arm.mbs.systemData.SetODE2Coordinates(q0, configuration=exu.ConfigurationType.Initial)
    ss = exu.SimulationSettings()
    ss.timeIntegration.endTime = float(t_end)
    ss.timeIntegration.numberOfSteps = int(round(t_end / dt))
    ss.timeIntegration.generalizedAlpha.spectralRadius = float(spectral_radius)
    ss.timeIntegration.newton.useModifiedNewton = False
    ss.timeIntegration.newton.relativeTolerance = 1e-8
    ss.timeIntegration.newton.absoluteTolerance = 1e-8
    ss.timeIntegration.verboseMode = 0
    _set_solver(ss, exu, sparse=True, sensors_period=sample)
    with _quiet(exu):
        arm.mbs.SolveDynamic(ss)
    arm.check_joints(tol=1e-7)
    data = [np.asarray(arm.mbs.GetSensorStoredData(s), float) for s in sensors]
    refs = [np.asarray(arm.mbs.GetNodeParameter(n, "referenceCoordinates"), float) for n in nodes]
    c = [d[:, 1:5] + r for d, r in zip(data, refs)]
    u = _tip_deflections(*c)
    return {"t": data[0][:, 0], "u_e1": u[0], "u_e2": u[1],
            "theta1": np.arctan2(c[0][:, 3], c[0][:, 2]),
            "a2": np.arctan2(c[2][:, 3], c[2][:, 2])}
