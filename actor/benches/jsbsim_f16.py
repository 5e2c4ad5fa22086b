"""JSBSim 1.3.3's own f16, flown through the manoeuvres Glidepath's F-16 is checked on.

    python actor/benches/jsbsim_f16.py            # needs pip install jsbsim==1.3.3

Trims level at 30,000 ft and 750 ft/s true airspeed (gear up, 120 Hz), then from that trim
flies each manoeuvre of `MANOEUVRES` with the stick and prints one line per figure:
`<manoeuvre> <figure> <value>`. `tests/flight_dynamics.rs` flies the same manoeuvres in
Glidepath and compares against these numbers; BENCHMARKS.md tabulates both. With
`--steps N` it instead times N `fdm.run()` steps and prints `jsbsim_f16_steps_per_s`.
"""
import math
import sys
import time

import jsbsim

DT = 1.0 / 120.0
FT = 0.3048

# name → (seconds flown, stick as a function of time and bank angle (deg): (elevator,
# aileron) in JSBSim's normalised units; negative elevator is aft stick). The phugoid is
# flown with the wings held level (aileron −0.02 per degree of bank): this F-16's spiral
# mode diverges within a minute from the 0.14° of bank JSBSim's trim leaves.
MANOEUVRES = {
    "elevator_pulse": (10.0, lambda t, phi: (-0.2 if 1.0 <= t < 1.5 else 0.0, 0.0)),
    "elevator_step": (10.0, lambda t, phi: (-0.05 if t >= 1.0 else 0.0, 0.0)),
    "aileron_doublet": (10.0, lambda t, phi: (0.0, 0.3 if 1.0 <= t < 2.0 else (-0.3 if 2.0 <= t < 3.0 else 0.0))),
    "phugoid": (400.0, lambda t, phi: (-0.1 if 1.0 <= t < 2.0 else 0.0, -0.02 * phi)),
}


def trimmed():
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.load_model("f16")
    fdm.set_dt(DT)
    fdm["ic/h-sl-ft"] = 30000.0
    fdm["ic/vt-fps"] = 750.0
    fdm["ic/gamma-deg"] = 0.0
    fdm["ic/psi-true-deg"] = 0.0
    fdm["ic/lat-geod-deg"] = 47.0
    fdm["ic/long-gc-deg"] = 122.0
    fdm["gear/gear-cmd-norm"] = 0.0
    fdm.run_ic()
    fdm["propulsion/set-running"] = -1
    fdm.run_ic()
    fdm.do_trim(1)
    return fdm


def phugoid(times, speeds):
    """Period and damping ratio from the true-airspeed oscillation after the first 20 s."""
    mean = sum(speeds[-len(speeds) // 2:]) / (len(speeds) // 2)
    crossings = [times[i] for i in range(1, len(speeds)) if times[i] > 20.0 and (speeds[i - 1] - mean) < 0 <= (speeds[i] - mean)]
    period = (crossings[-1] - crossings[0]) / (len(crossings) - 1)
    peaks = []
    for a, b in zip(crossings, crossings[1:]):
        window = [abs(s - mean) for t, s in zip(times, speeds) if a <= t < b]
        peaks.append(max(window))
    decrement = math.log(peaks[0] / peaks[-1]) / (len(peaks) - 1)
    zeta = decrement / math.sqrt(4 * math.pi**2 + decrement**2)
    return period, zeta


def main():
    if len(sys.argv) == 3 and sys.argv[1] == "--steps":
        fdm = trimmed()
        steps = int(sys.argv[2])
        start = time.perf_counter()
        for _ in range(steps):
            fdm.run()
        print(f"jsbsim_f16_steps_per_s {steps / (time.perf_counter() - start):.0f}")
        return
    fdm = trimmed()
    print(f"trim alpha_deg {fdm['aero/alpha-deg']:.4f}")
    print(f"trim elevator_deg {fdm['fcs/elevator-pos-deg']:.4f}")
    print(f"trim throttle_cmd {fdm['fcs/throttle-cmd-norm']:.5f}")
    print(f"trim pitch_trim_cmd {fdm['fcs/pitch-trim-cmd-norm']:.5f}")
    print(f"trim thrust_lbf {fdm['propulsion/engine/thrust-lbs']:.1f}")
    for name, (seconds, stick) in MANOEUVRES.items():
        fdm = trimmed()
        throttle, trim = fdm["fcs/throttle-cmd-norm"], fdm["fcs/pitch-trim-cmd-norm"]
        times, q, p, nz, phi, vt = [], [], [], [], [], []
        t = 0.0
        for _ in range(int(round(seconds / DT))):
            elevator, aileron = stick(t, fdm["attitude/phi-deg"])
            fdm["fcs/elevator-cmd-norm"] = elevator
            fdm["fcs/aileron-cmd-norm"] = aileron
            fdm["fcs/throttle-cmd-norm"] = throttle
            fdm["fcs/pitch-trim-cmd-norm"] = trim
            fdm.run()
            t += DT
            times.append(t)
            q.append(math.degrees(fdm["velocities/q-rad_sec"]))
            p.append(math.degrees(fdm["velocities/p-rad_sec"]))
            nz.append(-fdm["accelerations/n-pilot-z-norm"])
            phi.append(fdm["attitude/phi-deg"])
            vt.append(fdm["velocities/vt-fps"])
        if name == "phugoid":
            period, zeta = phugoid(times, vt)
            print(f"{name} period_s {period:.2f}")
            print(f"{name} damping_ratio {zeta:.4f}")
        elif name == "aileron_doublet":
            print(f"{name} peak_roll_rate_deg_s {max(p, key=abs):.3f}")
            print(f"{name} peak_bank_deg {max(phi, key=abs):.3f}")
        else:
            print(f"{name} peak_pitch_rate_deg_s {max(q, key=abs):.4f}")
            print(f"{name} peak_load_factor {max(nz):.4f}")


if __name__ == "__main__":
    main()
