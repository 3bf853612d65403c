# The car of configs/phev_parallel.yaml (case study 2 of the convex paper, Egardt et al., IEEE
# CSM 2014) with a continuously variable transmission in place of the 6-speed gearbox: the
# paper's CVT extension ("Continuously variable transmissions", worked out in its ref. [38]):
# the engine speed is a decision of the convex program, the engine's losses and limits convex
# in its squared speed, its rotational energy a state (docs/convex.md, "CVT").
# Everything but the gearbox and the engine's inertia is phev_parallel.yaml's, with its
# provenance: the `gearbox` below is of another `type`, so it replaces the stepped one whole
# instead of merging into it (docs/study-format.md, "extends").
# paper = the convex paper; convex.md = shared notes (the Chalmers group's public CVX code).
# The engine inertia and the CVT's data are not in the paper: each is "assumed, because ...".
extends: phev_parallel.yaml
name: phev-parallel-cvt
description: Parallel PHEV car with a CVT sizing engine, motor and battery under alpha_p = 1 and 120 km/h

components:
  engine:
    inertia_kgm2: 0.15           # assumed, because the paper gives none: crank and flywheel of a 1.4-1.6 L four-cylinder engine (0.1-0.2 typical), scaled with the engine
  gearbox:
    type: cvt
    source: "the paper's CVT extension (ref. [38]); ratios, efficiency, motor gear and inertia assumed"
    # assumed, because ref. [38]'s CVT data are not at hand: the 6-speed's range (3.6 .. 0.65),
    # so that every gear's engine speed is open to the CVT (a spread of 5.5, within the 5-7 of
    # production belt CVTs)
    ratio_min: 0.65
    ratio_max: 3.6
    # assumed equal to the 6-speed's 97 % (the paper's) so that the comparison isolates the free
    # engine speed; a belt CVT is nearer 0.90-0.93 (docs/convex.md reports 0.92 as well)
    efficiency: 0.97
    # assumed: the motor drives the CVT output through a fixed gear, the highest that keeps it
    # below its 8,594 rpm at the cycle's 131 km/h (8,100 rpm; the 6-speed's second gear, 2.1,
    # would over-speed it)
    motor_ratio: 1.9
    input_inertia_kgm2: 0.02    # assumed: primary pulley and launch clutch drum
