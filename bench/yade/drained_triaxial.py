# A drained triaxial test in YADE, set up like vgl's cuboid test for a side-by-side timing:
# N spheres (radius ratio 1.5) in a 50 x 100 x 50 mm box of six frictionless walls (the axial
# direction is YADE's y), linear contact with K^n = 2 E r1 r2 / (r1 + r2) and k^s = 0.5 K^n
# (FrictMat: young = E_c, poisson = the stiffness ratio), local damping 0.7; isotropic
# compaction by radius growth to 100 kPa (friction 0.1), then friction 0.5 and strain-controlled
# shearing at a constant rate with the lateral stress held. Prints one JSON line.
#   yade -n -x bench/yade/drained_triaxial.py N RATE MAX_STRAIN [CURVE.csv]
import json
import math
import sys
import time

from yade import pack, utils  # noqa: F401  (yade's builtins: O, Vector3, engines)

args = [a for a in sys.argv[1:] if not a.endswith(".py")]
N = int(args[0]) if len(args) > 0 else 2000
RATE = float(args[1]) if len(args) > 1 else 1.0
MAX_STRAIN = float(args[2]) if len(args) > 2 else 0.05
CURVE = args[3] if len(args) > 3 else None
SIGMA = 100e3

t_start = time.time()
mn, mx = Vector3(0, 0, 0), Vector3(0.05, 0.10, 0.05)
O.materials.append(FrictMat(young=5e7, poisson=0.5, frictionAngle=math.atan(0.1), density=2650, label="grains"))
O.materials.append(FrictMat(young=5e7, poisson=0.5, frictionAngle=0, density=0, label="walls"))
walls = aabbWalls([mn, mx], thickness=0, material="walls")
O.bodies.append(walls)
sp = pack.SpherePack()
sp.makeCloud(mn, mx, -1, 0.2, N, False, 0.95, seed=1)
sp.toSimulation(material="grains")

triax = TriaxialStressController(maxMultiplier=1.0 + 2e4 / 5e7, finalMaxMultiplier=1.0 + 2e3 / 5e7,
                                 thickness=0, stressMask=7, internalCompaction=True)
triax.goal1 = triax.goal2 = triax.goal3 = -SIGMA
O.engines = [
    ForceResetter(),
    InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Box_Aabb()]),
    InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Box_Sphere_ScGeom()],
                    [Ip2_FrictMat_FrictMat_FrictPhys()],
                    [Law2_ScGeom_FrictPhys_CundallStrack()]),
    GlobalStiffnessTimeStepper(active=1, timeStepUpdateInterval=100, timestepSafetyCoefficient=0.5),
    triax,
    NewtonIntegrator(damping=0.7),
]

# Isotropic compaction: until the mean stress is within 0.5% of the target and the
# unbalanced force ratio below 1e-3 (vgl's consolidation criteria).
while True:
    O.run(1000, True)
    if abs(-SIGMA - triax.meanStress) / SIGMA < 0.005 and unbalancedForce() < 1e-3:
        break
    if O.iter > 2000000:
        break
t_consolidated = time.time()
steps_consolidation = O.iter

# Shearing: friction 0.5, axial strain rate on y, lateral stress held.
triax.internalCompaction = False
setContactFriction(math.atan(0.5))
triax.stressMask = 5
triax.goal1 = triax.goal3 = -SIGMA
triax.goal2 = -RATE
h0 = O.bodies[triax.wall_top_id].state.pos[1] - O.bodies[triax.wall_bottom_id].state.pos[1]
peak_q = 0.0
curve = []
while True:
    O.run(200, True)
    h = O.bodies[triax.wall_top_id].state.pos[1] - O.bodies[triax.wall_bottom_id].state.pos[1]
    eps = (h0 - h) / h0
    s1 = -triax.stress(triax.wall_top_id)[1]
    s3 = -0.5 * (triax.stress(triax.wall_left_id)[0] + triax.stress(triax.wall_front_id)[2])
    q = s1 - s3
    peak_q = max(peak_q, q)
    curve.append((eps, q))
    if eps >= MAX_STRAIN:
        break
t_end = time.time()
if CURVE:
    with open(CURVE, "w") as f:
        for eps, q in curve:
            f.write(f"{eps},{q}\n")
print(json.dumps({
    "code": "yade 2023.02a", "grains": N, "rate_per_s": RATE, "max_axial_strain": MAX_STRAIN,
    "porosity_after_consolidation": triax.porosity,
    "steps_consolidation": steps_consolidation, "steps_total": O.iter,
    "wall_s_preparation_consolidation": t_consolidated - t_start,
    "wall_s_shearing": t_end - t_consolidated, "wall_s_total": t_end - t_start,
    "peak_q_pa": peak_q, "dt_s": O.dt,
    "particle_steps_per_s": N * O.iter / (t_end - t_start),
}))
O.exitNoBacktrace()
