# Gain presets (loaded by ftc_core.gains.load_preset; validated on load).
#
# Schema:
#   <preset name>:
#     description: free text (source in the paper)
#     eso:                       # extended state observer, Eq. 10, and filter, Eq. 54
#       alpha: [a1, a2, a3]      # s^3 + a1 s^2 + a2 s + a3 must be Hurwitz
#       eps: e                   # scalar or one per joint, 0 < eps < 1
#       v: v                     # low-pass filter coefficient, 0 < v <= 1 (1 = no filter)
#     detection:                 # monitoring thresholds on the torque estimate (Figs. 10, 13)
#       lower, upper:            # [N m], scalar or one per joint, lower < upper
#       persistence: p           # samples outside the band before a joint is detected
#     controllers:               # one entry per law: pftc_smc, aftc_smc, aftc_ssmc
#       <law>:
#         c, k1, k2, lam:        # required; scalar or one per joint (diagonal gains)
#         alpha, kappa, k3:      # aftc_ssmc only (default 0); Theorem 2 needs k3 > kappa
#         psi, gamma:            # synchronisation / cross-coupling weights (Eq. 18, 20), default 1
# Units: c, alpha, kappa [1/s]; k1 [N m]; k2 [N m s/rad]; k3 [N m/rad]; lam [rad/s].

paper_simulation:
  description: Le & Kang, Sec. 5.1 (ESO, eps = 0.01 chosen) and Sec. 5.2 (laws, lambda of Eq. 49); no filter
  eso: {alpha: [8.0, 28.0, 7.0], eps: 0.01, v: 1.0}
  # detection: +-1.5 x the fault-free max |torque estimate| over the whole run (the detector
  # latches from step 0), rounded up to 0.5 N m, at least 0.5 N m, on held-apart runs of the
  # setting (ftc_core.calibration, scripts/calibrate_thresholds.py; docs/reproduction.md)
  detection: {lower: [-0.5, -0.5, -0.5], upper: [0.5, 0.5, 0.5], persistence: 5}
  controllers:
    pftc_smc: {c: 7.0, k1: 220.0, k2: 250.0, lam: 1.7}
    aftc_smc: {c: 7.0, k1: 220.0, k2: 250.0, lam: 1.7}
    aftc_ssmc: {c: 7.0, alpha: 20.0, kappa: 0.5, k1: 220.0, k2: 250.0, k3: 30.0, lam: 1.7}

paper_experiment:
  description: >-
    Le & Kang, Sec. 6.2 (ESO, filter v = 0.05, AFTC-SMC and AFTC-SSMC, lambda = 1.6). The paper
    gives no PFTC-SMC gains for the experiment (Remark 2); pftc_smc here is an assumption: the
    AFTC-SMC gains, as Sec. 5.2 uses equal gains for the two SMC laws.
  eso: {alpha: [2.0, 3.0, 0.3], eps: 0.01, v: 0.05}
  # detection: calibrated as above on held-apart runs of the experiment setting (other plant
  # model errors drawn with a seed; scripts/calibrate_thresholds.py)
  detection: {lower: [-3.5, -16.5, -11.5], upper: [3.5, 16.5, 11.5], persistence: 5}
  controllers:
    pftc_smc: {c: 3.0, k1: [50.0, 110.0, 90.0], k2: [50.0, 100.0, 90.0], lam: 1.6}
    aftc_smc: {c: 3.0, k1: [50.0, 110.0, 90.0], k2: [50.0, 100.0, 90.0], lam: 1.6}
    aftc_ssmc: {c: 3.0, alpha: 3.0, kappa: 1.5, k1: [50.0, 110.0, 90.0], k2: [50.0, 100.0, 90.0],
                k3: 30.0, lam: 1.6}
