"""JSBSim's own c172p, engine off, timed the way Glidepath's physics bench is.

Prints one line: `jsbsim_steps_per_s <value> thrust_lbf <value>`.
Used by `cargo bench -p glidepath-actor --bench physics`; needs `pip install jsbsim==1.3.3`.
"""
import sys
import time

import jsbsim


def main() -> None:
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 200_000
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.load_model("c172p")
    fdm.set_dt(1.0 / 120.0)
    fdm["ic/h-sl-ft"] = 3000.0
    fdm["ic/vc-kts"] = 65.0
    fdm["ic/gamma-deg"] = -6.0
    fdm["ic/psi-true-deg"] = 0.0
    # Engine off: no magnetos, no fuel, no throttle; `set-running` with an explicit index
    # (the bare property starts engine 0, the bug in paper 004's public code).
    fdm["propulsion/engine[0]/set-running"] = 0
    fdm["fcs/throttle-cmd-norm"] = 0.0
    fdm["fcs/mixture-cmd-norm"] = 0.0
    fdm["propulsion/magneto_cmd"] = 0
    fdm.run_ic()
    for _ in range(120):
        fdm.run()
    thrust = fdm["propulsion/engine/thrust-lbs"]
    fdm.run_ic()
    start = time.perf_counter()
    for i in range(steps):
        if i % 20_000 == 0:
            fdm.run_ic()
        fdm.run()
    elapsed = time.perf_counter() - start
    print(f"jsbsim_steps_per_s {steps / elapsed:.0f} thrust_lbf {thrust:.3f}")


if __name__ == "__main__":
    main()
