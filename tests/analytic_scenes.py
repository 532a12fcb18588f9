"""Closed-form stand-ins for the impact, incline and roll scenes, for diagnosis tests without DEM.

``respond`` has the simulator's ``run_fn`` signature. Each observable depends on the material the way
the physics does, roughly, so the candidates leave distinct fingerprints and some confound:

- impact restitution: e = e_pair * max(v, 1)^-alpha * exp(-k / (v^2 + 0.05)), k = cohesion / 1e4
  (cohesion damps slow rebounds, speed-dependent restitution fast ones); contact duration grows with k;
- incline acceleration: a = g (sin th - mu cos th), mu = mu_s * r + 0.3 k (kinetic friction ratio r
  lowers it like a lower mu_s would; cohesion raises it like a higher one);
- roll distance on an incline from rest or a level roll-out: rolling resistance mu_r + 0.02 k.
"""

import math

G = 9.81


def respond(scene, p, material, output_dir, *, seed, rayleigh_fraction, solver, device):
    ext = material.get("extensions", {})
    k = ext.get("cohesion", {}).get("energy_density", 0.0) / 1e4
    ratio = ext.get("kinetic_friction", {}).get("kinetic_ratio", 1.0)
    alpha = ext.get("speed_restitution", {}).get("speed_exponent", 0.0)
    pair = material["fjf_steel"]
    if scene == "impact":
        v = p["impact_speed_m_s"]
        e = pair["restitution"] * max(v, 1.0) ** (-alpha) * math.exp(-k / (v * v + 0.05))
        return {"complete": True, "restitution_measured": e, "contact_duration_s": 3e-3 * (1 + k) * v ** -0.2,
                "max_overlap_m": 1e-4 * v}
    if scene == "incline":
        th = math.radians(p["incline_deg"])
        mu = pair["static_friction"] * ratio + 0.3 * k
        return {"complete": True, "acceleration_m_s2": max(G * (math.sin(th) - mu * math.cos(th)), 0.0), "drift_m": 0.0}
    if scene == "roll":
        th, v0, t = math.radians(p["incline_deg"]), p["initial_speed_m_s"], p["duration_s"]
        a = 5 / 7 * G * (math.sin(th) - (pair["rolling_friction"] + 0.02 * k) * math.cos(th))
        d = v0 * t + 0.5 * a * t * t
        if a < 0:
            d = min(d, v0 * v0 / (-2 * a))
        return {"complete": True, "distance_m": d, "acceleration_m_s2": a}
    raise KeyError(f"no closed form for scene {scene!r}")


def failing(scene, p, material, output_dir, *, seed, rayleigh_fraction, solver, device):
    """Every run blows up."""
    return {"complete": False, "error": "blown up at step 7: particle 0 faster than solver.max_speed_m_s"}


def heap(scene, p, material, output_dir, *, seed, rayleigh_fraction, solver, device):
    """A repose heap whose angle rises with FJF-FJF friction, with seed-to-seed scatter of 2 deg."""
    import numpy as np

    angle = 20.0 + 12.0 * material["fjf_fjf"]["static_friction"] + np.random.default_rng(seed).normal(0.0, 2.0)
    return {"complete": True, "angle_of_repose_deg": float(angle), "heap_height_m": 0.1}


def groove(scene, p, material, output_dir, *, seed, rayleigh_fraction, solver, device):
    """A guide-groove flow rate (kg/s) that rises with the incline and falls with FJF-steel friction (a
    kinetic-friction ratio r lowers the friction it feels), with 4 % seed-to-seed scatter."""
    import numpy as np

    th = math.radians(p["incline_deg"])
    ratio = material.get("extensions", {}).get("kinetic_friction", {}).get("kinetic_ratio", 1.0)
    mu = material["fjf_steel"]["static_friction"] * ratio
    rate = 0.2 + 4.0 * max(math.sin(th) - 0.5 * mu * math.cos(th), 0.0)
    noise = np.random.default_rng([seed, int(p["incline_deg"])]).normal(0.0, 0.04)
    return {"complete": True, "mass_flow_rate_kg_s": rate * (1.0 + noise)}


def sized(scene, p, material, output_dir, *, seed, rayleigh_fraction, solver, device):
    """A groove and a heap whose responses depend on the batch's size the way a cheap twin's may: the groove's
    flow rate A(n) (sin th - 0.5 mu_s r cos th) + 0.1 n / 300 kg/s with A(100) = 4 and A(300) = 6 (at 300 fruit
    1.5 times as sensitive to the friction as at 100), 4 % seed scatter; the heap's angle 20 + 12 mu_ff
    (1 + n / 2000) deg with 2 deg x sqrt(200 / n) scatter. ``sized.calls`` records (scene, n, kinetic ratio)."""
    import numpy as np

    n = float(p["n_particles"])
    ratio = material.get("extensions", {}).get("kinetic_friction", {}).get("kinetic_ratio", 1.0)
    sized.calls.append((scene, n, ratio))
    if scene == "groove":
        th = math.radians(p["incline_deg"])
        mu = material["fjf_steel"]["static_friction"] * ratio
        a = 4.0 + 2.0 * (n - 100.0) / 200.0
        rate = 0.1 * n / 300.0 + a * max(math.sin(th) - 0.5 * mu * math.cos(th), 0.0)
        noise = np.random.default_rng([seed, int(p["incline_deg"]), int(n)]).normal(0.0, 0.04)
        return {"complete": True, "mass_flow_rate_kg_s": rate * (1.0 + noise)}
    if scene == "repose":
        angle = 20.0 + 12.0 * material["fjf_fjf"]["static_friction"] * (1.0 + n / 2000.0)
        noise = np.random.default_rng([seed, int(n)]).normal(0.0, 2.0 * math.sqrt(200.0 / n))
        return {"complete": True, "angle_of_repose_deg": float(angle + noise), "heap_height_m": 0.1}
    raise KeyError(f"no sized stand-in for scene {scene!r}")


sized.calls = []
