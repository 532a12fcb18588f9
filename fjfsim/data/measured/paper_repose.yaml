# The reference paper's one physical measurement (Shi et al. 2022, section 2.4; ../paper/reported_results.csv):
# angle of repose of fallen jujube fruit by cylinder lifting, 29.85 deg, the arithmetic mean of 3 tests,
# each photographed from 2 views 90 deg apart with both flanks measured (12 flank angles in all).
# The paper does NOT report the SD. ASSUMED here: 1.0 deg between tests (n = 3), a typical test-to-test
# scatter of cylinder-lift repose angles of agricultural particles; replace it with the real one if known.
# The scene's cylinder size and fruit size distribution are assumptions too (ERRATA item 8).
# One condition: `fjfsim task=diagnose data=paper_repose` reports the residual and its significance (three
# full repose runs, ~20 min on 2 cores) but cannot cross-validate a cause (that needs >= 3 conditions).
dataset: paper_repose
synthetic: false
provenance: "Shi et al. (2022), Calibration and Tests for the Discrete Element Simulation Parameters of Fallen Jujube Fruit, section 2.4: cylinder lifting, 450 mm steel disc, lift at 20 mm/s, image processing"
measurements:
  - name: angle_of_repose
    scene: repose
    conditions: {}
    observable: angle_of_repose_deg
    mean: 29.85
    sd: 1.0
    n: 3
    notes: "SD not reported by the paper; 1.0 deg assumed (see the file header)"
