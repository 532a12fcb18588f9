# What the reference paper measured (Shi et al. 2022; ../paper/reported_results.csv), as data.
#
# 1. Angle of repose of fallen jujube fruit by cylinder lifting (section 2.4): 29.85 deg, the arithmetic
#    mean of 3 tests, each photographed from 2 views 90 deg apart with both flanks measured (12 flank angles
#    in all). The paper does NOT report the SD. ASSUMED here: 1.0 deg between tests (n = 3), a typical
#    test-to-test scatter of cylinder-lift repose angles of agricultural particles (sd_assumed: true);
#    replace it with the real one if known. The scene's cylinder size and fruit size distribution are
#    assumptions too (ERRATA item 8).
# 2. Guide-groove flow rate at inclines of 15-35 deg (section 3.2.2): the paper gives only the relative
#    error of its own EDEM model against its physical test -- mean 5.84 %, largest 11.38 % at 15 deg,
#    smallest 2.40 % at 20 deg. The flow rates themselves (simulated and measured) are only in Figure 9,
#    which is not available, and neither their SD nor the number of repeats is given: these are
#    `reported_errors`, not measurements; the diagnosis says what they allow one to conclude.
#
# `fjfsim task=diagnose data=paper` reports the residual of the repose angle and its significance (full
# repose runs, ~7 min each on 2 cores) but cannot name a cause from one condition.
dataset: paper
synthetic: false
provenance: "Shi et al. (2022), Calibration and Tests for the Discrete Element Simulation Parameters of Fallen Jujube Fruit"
measurements:
  - name: angle_of_repose
    scene: repose
    conditions: {}
    observable: angle_of_repose_deg
    mean: 29.85
    sd: 1.0
    sd_assumed: true
    n: 3
    provenance: "Shi et al. (2022), section 2.4: cylinder lifting, 450 mm steel disc, lift at 20 mm/s, image processing"
    notes: "SD not reported by the paper; 1.0 deg assumed (see the file header)"
reported_errors:
  - scene: groove
    observable: mass_flow_rate_kg_s
    statistic: mean_absolute
    over: "inclines 15-35 deg"
    relative_error_pct: 5.84
    compared: "the paper's EDEM model (calibrated parameters) against its physical guide-groove test"
    provenance: "Shi et al. (2022), section 3.2.2 and abstract"
  - scene: groove
    observable: mass_flow_rate_kg_s
    statistic: at_condition
    conditions: {incline_deg: 15}
    relative_error_pct: 11.38
    compared: "the paper's EDEM model (calibrated parameters) against its physical guide-groove test"
    provenance: "Shi et al. (2022), section 3.2.2 (the largest error)"
  - scene: groove
    observable: mass_flow_rate_kg_s
    statistic: at_condition
    conditions: {incline_deg: 20}
    relative_error_pct: 2.40
    compared: "the paper's EDEM model (calibrated parameters) against its physical guide-groove test"
    provenance: "Shi et al. (2022), section 3.2.2 (the smallest error)"
