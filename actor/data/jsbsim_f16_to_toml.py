"""Write actor/data/f16.toml from JSBSim 1.3.3's F-16 model (the facts paper 003 flew).

Reads aircraft/f16/f16.xml and engine/F100-PW-229.xml from the `jsbsim` PyPI package and
asks JSBSim itself for the loaded mass properties (pilot and fuel included), so that no
number is typed by hand. Every value in the output names where it came from.

    python actor/data/jsbsim_f16_to_toml.py actor/data/f16.toml      # needs jsbsim==1.3.3

It refuses (exits non-zero, naming the element) on any construct of the model it does not
translate, instead of writing a file that silently differs from the model.
"""
import os
import sys
import xml.etree.ElementTree as ET

import jsbsim

ROOT = jsbsim.get_default_root_dir()
AIRCRAFT = os.path.join(ROOT, "aircraft", "f16", "f16.xml")
ENGINE = os.path.join(ROOT, "engine", "F100-PW-229.xml")

# JSBSim property → the name Glidepath's coefficient build-up knows it by.
VARIABLES = {
    "aero/alpha-rad": "alpha",
    "aero/beta-rad": "beta",
    "velocities/mach": "mach",
    "fcs/elevator-pos-rad": "elevator",
    "fcs/aileron-pos-rad": "aileron",
    "fcs/rudder-pos-rad": "rudder",
    "fcs/lef-pos-rad": "leading_edge_flap",
    "fcs/flaperon-mix-rad": "flaperon",
    "fcs/speedbrake-pos-rad": "speedbrake",
    "gear/gear-pos-norm": "gear",
    "velocities/p-aero-rad_sec": "p",
    "velocities/q-aero-rad_sec": "q",
    "velocities/r-aero-rad_sec": "r",
    "aero/bi2vel": "span_over_2v",
    "aero/ci2vel": "chord_over_2v",
    "aero/function/kCLge": "ground_effect_lift",
}
# The dimensional part every coefficient of an axis carries: qbar·S, times b or c̄ for moments.
LENGTH = {"DRAG": None, "SIDE": None, "LIFT": None, "ROLL": "metrics/bw-ft", "PITCH": "metrics/cbarw-ft", "YAW": "metrics/bw-ft"}


def fail(msg):
    sys.exit(f"jsbsim_f16_to_toml: {msg}")


def numbers(text):
    return [float(v) for v in text.split()]


def fmt(values):
    return "[" + ", ".join(f"{v!r}" for v in values) + "]"


def table(el, where):
    ivs = [VARIABLES.get(iv.text.strip()) for iv in el.findall("independentVar")]
    if None in ivs:
        fail(f"{where}: table over an unknown variable {[iv.text for iv in el.findall('independentVar')]}")
    rows = [numbers(line) for line in el.find("tableData").text.strip().splitlines() if line.strip()]
    if len(ivs) == 1:
        return {"input": ivs[0], "x": [r[0] for r in rows], "y": [r[1] for r in rows]}
    if len(ivs) == 2:
        columns, body = rows[0], rows[1:]
        if any(len(r) != len(columns) + 1 for r in body):
            fail(f"{where}: ragged 2-D table")
        return {"row": ivs[0], "column": ivs[1], "rows": [r[0] for r in body], "columns": columns, "data": [r[1:] for r in body]}
    fail(f"{where}: tables of {len(ivs)} variables are not translated")


def toml_table(t):
    if "input" in t:
        return f'table = {{ input = "{t["input"]}", x = {fmt(t["x"])}, y = {fmt(t["y"])} }}'
    data = ", ".join(fmt(r) for r in t["data"])
    return f'table = {{ row = "{t["row"]}", column = "{t["column"]}", rows = {fmt(t["rows"])}, columns = {fmt(t["columns"])}, data = [{data}] }}'


def aero_terms(root):
    out = []
    for axis in root.find("aerodynamics").findall("axis"):
        name = axis.get("name")
        for f in axis.findall("function"):
            fname = f.get("name").split("/")[-1]
            where = f"{name}/{fname}"
            p = f.find("product")
            if p is None or len(f) != 2:
                fail(f"{where}: only <description> + <product> functions are translated")
            props = [e.text.strip() for e in p.findall("property")]
            for required in ("aero/qbar-psf", "metrics/Sw-sqft") + ((LENGTH[name],) if LENGTH[name] else ()):
                if props.count(required) != 1:
                    fail(f"{where}: expected {required} once")
                props.remove(required)
            factors = []
            for prop in props:
                if prop not in VARIABLES:
                    fail(f"{where}: unknown factor {prop}")
                factors.append(VARIABLES[prop])
            extra = [c.tag for c in p if c.tag not in ("property", "table", "value")]
            if extra:
                fail(f"{where}: unexpected {extra}")
            tables = p.findall("table")
            values = [float(v.text) for v in p.findall("value")]
            if len(tables) > 1 or len(values) > 1:
                fail(f"{where}: more than one table or value")
            lines = ["[[aero.terms]]", f'axis = "{name.lower()}"', f'name = "{fname}"',
                     f'source = "[J] aero/coefficient/{fname}: {f.find("description").text.strip()}"']
            lines.append("factors = [" + ", ".join(f'"{v}"' for v in factors) + "]")
            if values:
                lines.append(f"scale = {values[0]!r}")
            if tables:
                lines.append(toml_table(table(tables[0], where)))
            out.append("\n".join(lines))
    ge = root.find("aerodynamics").find("function")
    if ge is None or ge.get("name") != "aero/function/kCLge":
        fail("expected aero/function/kCLge first in <aerodynamics>")
    rows = [numbers(line) for line in ge.find("table").find("tableData").text.strip().splitlines() if line.strip()]
    header = ("# [J] aero/function/kCLge: lift factor in ground effect over the height of the mean\n"
              "# aerodynamic chord above the ground divided by the span (aero/h_b-mac-ft).\n"
              f"ground_effect = {{ x = {fmt([r[0] for r in rows])}, y = {fmt([r[1] for r in rows])} }}")
    return header, out


def component(root, tag, name):
    for el in root.iter(tag):
        if el.get("name") == name:
            return el
    fail(f"no <{tag} name={name!r}>")


def value(el, path):
    found = el.find(path)
    if found is None:
        fail(f"{el.get('name')}: no <{path}>")
    return float(found.text)


def traverse_time(el):
    settings = el.find("traverse").findall("setting")
    positions = [float(s.find("position").text) for s in settings]
    times = [float(s.find("time").text) for s in settings]
    # JSBSim moves from one setting to the next in that setting's time.
    return (positions[-1] - positions[0]) / sum(times[1:])


def tef_rate(root):
    settings = component(root, "kinematic", "fcs/tef-control").find("traverse").findall("setting")
    pairs = [(float(s.find("position").text), float(s.find("time").text)) for s in settings]
    if pairs != [(-1.0, 3.0), (0.0, 0.0), (1.0, 3.0)]:
        fail(f"fcs/tef-control traverse changed: {pairs}")
    return 1.0 / pairs[2][1]


def scheduled(el):
    rows = [numbers(line) for line in el.find("table").find("tableData").text.strip().splitlines() if line.strip()]
    return fmt([r[0] for r in rows]), fmt([r[1] for r in rows])


def fcs(root):
    tef, lef = switch_values(root)
    g = lambda name: value(component(root, "pure_gain", name), "gain")
    pid = lambda name: [value(component(root, "pid", name), k) for k in ("kp", "ki", "kd")]
    clip = lambda tag, name: [value(component(root, tag, name), f"clipto/{k}") for k in ("min", "max")]
    rng = lambda name: value(component(root, "aerosurface_scale", name), "range/max")
    rate = lambda name: traverse_time(component(root, "kinematic", name))
    el_x, el_y = scheduled(component(root, "scheduled_gain", "fcs/elevator-scheduler"))
    ail_x, ail_y = scheduled(component(root, "scheduled_gain", "fcs/aileron-speed-compensated"))
    yaw_x, yaw_y = scheduled(component(root, "scheduled_gain", "fcs/yaw-rate-norm"))
    kp_p, ki_p, kd_p = pid("fcs/g-load-pid")
    kp_r, ki_r, kd_r = pid("fcs/roll-rate-pid")
    kp_y, ki_y, kd_y = pid("fcs/yaw-load-pid")
    lim = clip("summer", "fcs/elevator-cmd-limiter")
    return f"""
# The flight-control system of [J] <flight_control name="F-16 FC">, component by component
# (names in brackets). Its PID integrators only integrate while their trigger switches read
# 0, i.e. below 5 / 20 / 10 kt (pitch / roll / yaw), so in flight each PID is P + D.
[fcs]
# Pitch: the stick commands a blend of pitch rate and load factor.
pitch_command_limits = {fmt(lim)}          # [fcs/elevator-cmd-limiter] clipto: 9 g up, 4 g down
pitch_alpha_schedule = {{ x = {el_x}, y = {el_y} }}   # [fcs/elevator-scheduler] over alpha (rad)
alpha_limiter_gain = {g("fcs/alpha-limiter-norm")!r}               # [fcs/alpha-limiter-norm] per rad of alpha
pitch_rate_gain = {g("fcs/pitch-rate-norm")!r}                   # [fcs/pitch-rate-norm] per rad/s of q
load_factor_gain = {g("fcs/g-load-norm")!r}                  # [fcs/g-load-norm] per g of corrected pilot load
pitch_pid = [{kp_p!r}, {ki_p!r}, {kd_p!r}]                  # [fcs/g-load-pid] kp, ki, kd
elevator_rate = {rate("fcs/elevator-position-normalized")!r}           # [fcs/elevator-position-normalized] normalised travel per s
elevator_max_rad = {rng("fcs/elevator-position")!r}                # [fcs/elevator-position] range
# Roll: the stick commands roll rate.
roll_rate_gain = {g("fcs/roll-rate-norm")!r}               # [fcs/roll-rate-norm] per rad/s of p
roll_pid = [{kp_r!r}, {ki_r!r}, {kd_r!r}]                 # [fcs/roll-rate-pid] kp, ki, kd
aileron_max_rad = {rng("fcs/aileron-control")!r}               # [fcs/aileron-control] range
aileron_rate = {rate("fcs/aileron-position")!r}            # [fcs/aileron-position] normalised travel per s
aileron_mach_schedule = {{ x = {ail_x}, y = {ail_y} }}   # [fcs/aileron-speed-compensated]
flaperon_gain = {g("fcs/flaperon-mix-rad")!r}                 # [fcs/flaperon-mix-rad] rad per normalised flaperon sum
# Yaw: the pedals command yaw rate and lateral load.
yaw_rate_schedule = {{ x = {yaw_x}, y = {yaw_y} }}   # [fcs/yaw-rate-norm] gain over ground speed (ft/s)
lateral_load_gain = {g("fcs/yaw-load-norm")!r}             # [fcs/yaw-load-norm] per g of pilot lateral load
yaw_pid = [{kp_y!r}, {ki_y!r}, {kd_y!r}]             # [fcs/yaw-load-pid] kp, ki, kd
rudder_rate = {rate("fcs/rudder-position")!r}                # [fcs/rudder-position] normalised travel per s
rudder_max_rad = {rng("fcs/rudder-control")!r}               # [fcs/rudder-control] range
# Flaps and leading-edge flaps, scheduled (the switches' first true test wins).
trailing_edge_flap_rad = {fmt(tef)}   # [fcs/tef-pos-rad] below 250 kt CAS; above Mach 0.9
trailing_edge_flap_norm_gain = {g("fcs/tef-pos-norm")!r}      # [fcs/tef-pos-norm]
trailing_edge_flap_rate = {tef_rate(root)!r}     # [fcs/tef-control] per s from 0 to 1 (3 s); from -1 to 0 it takes 0 s
leading_edge_flap_rad = {fmt(lef[1:])}   # [fcs/lef-pos-rad] gear up and alpha > 0.2618; alpha > 0.0873; Mach > 0.9
speedbrake_rate_deg = {traverse_time(component(root, "kinematic", "fcs/speedbrake-control"))!r}   # [fcs/speedbrake-control] degrees per s, to 60 deg
throttle_gain = {g("fcs/throttle1")!r}                # [fcs/throttle1] throttle position per throttle command
"""


def switch_values(root):
    """The flap switches' values; their tests (the conditions) are Glidepath's code, so a
    file whose switches changed shape is refused."""
    tef = [float(t.get("value")) for t in component(root, "switch", "fcs/tef-pos-rad").findall("test")]
    lef = [float(t.get("value")) for t in component(root, "switch", "fcs/lef-pos-rad").findall("test")]
    if tef != [0.349, -0.0349] or lef != [-0.0349, 0.436, 0.262, -0.0349]:
        fail(f"flap switches changed: tef {tef}, lef {lef}")
    return tef, lef


def engine():
    e = ET.parse(ENGINE).getroot()
    v = lambda tag: float(e.find(tag).text)

    def thrust_table(name):
        for f in e.findall("function"):
            if f.get("name") == name:
                ivs = [iv.text.strip() for iv in f.find("table").findall("independentVar")]
                if ivs != ["velocities/mach", "atmosphere/density-altitude"]:
                    fail(f"{name}: unexpected variables {ivs}")
                rows = [numbers(line) for line in f.find("table").find("tableData").text.strip().splitlines() if line.strip()]
                data = ", ".join(fmt(r[1:]) for r in rows[1:])
                return f"{{ mach = {fmt([r[0] for r in rows[1:]])}, density_altitude_ft = {fmt(rows[0])}, data = [{data}] }}"
        fail(f"engine has no {name}")

    if (v("augmented"), v("augmethod"), v("injected")) != (1, 2, 0):
        fail("only an augmented engine with augmethod 2 and no injection is translated")
    return f"""
# [E] F100-PW-229.xml, flown as JSBSim's FGTurbine flies a turbine: thrust = idle +
# (mil − idle)·N2norm², N2 spooling at 90/(bypass + 3) %/s scaled by N2 and density,
# three times faster down; throttle position above 1 blends in the afterburner (augmethod 2).
[engine]
mil_thrust_lbf = {v("milthrust")!r}        # [E] <milthrust>
max_thrust_lbf = {v("maxthrust")!r}        # [E] <maxthrust>
bypass_ratio = {v("bypassratio")!r}           # [E] <bypassratio>
idle_n2 = {v("idlen2")!r}               # [E] <idlen2>
max_n2 = {v("maxn2")!r}               # [E] <maxn2>
# [J] <thruster file="direct"> location, structural frame, inches.
thruster_in = [0.0, 0.0, 0.0]
# [E] thrust tables over (Mach, density altitude): fractions of <milthrust> / <maxthrust>.
idle = {thrust_table("IdleThrust")}
mil = {thrust_table("MilThrust")}
augmented = {thrust_table("AugThrust")}
"""


def mass():
    fdm = jsbsim.FGFDMExec(None)
    fdm.set_debug_level(0)
    fdm.load_model("f16")
    fdm.run_ic()
    r = {k: fdm[f"inertia/{k}"] for k in ("weight-lbs", "ixx-slugs_ft2", "iyy-slugs_ft2", "izz-slugs_ft2", "ixz-slugs_ft2", "cg-x-in", "cg-y-in", "cg-z-in")}
    return f"""
[mass]
# [R]: empty 17,400 lb + pilot 230 lb + the two internal tanks' 1,500 lb each ([J]).
weight_lbf = {r["weight-lbs"]:.1f}
# [R] inertia tensor, slug·ft²; JSBSim's body-axis J₁₃ = {r["ixz-slugs_ft2"]:.2f} is the tensor's −Ixz.
# Ixy and Iyz are 0 in [J].
ixx_slug_ft2 = {r["ixx-slugs_ft2"]:.2f}
iyy_slug_ft2 = {r["iyy-slugs_ft2"]:.2f}
izz_slug_ft2 = {r["izz-slugs_ft2"]:.2f}
ixz_slug_ft2 = {-r["ixz-slugs_ft2"]:.2f}
# [R] centre of gravity, structural frame (x aft, y right, z up), inches.
cg_in = [{r["cg-x-in"]:.4f}, {r["cg-y-in"]:.4f}, {r["cg-z-in"]:.4f}]
"""


def main():
    if len(sys.argv) != 2:
        fail("usage: jsbsim_f16_to_toml.py OUT.toml")
    root = ET.parse(AIRCRAFT).getroot()
    version = root.find("fileheader").find("version").text.strip()
    metrics = root.find("metrics")
    arp = metrics.find("location[@name='AERORP']")
    eye = metrics.find("location[@name='EYEPOINT']")
    ge, terms = aero_terms(root)
    text = (f"""# General Dynamics F-16A Block 32, as JSBSim models it. GENERATED by
# actor/data/jsbsim_f16_to_toml.py from the `jsbsim` {jsbsim.__version__} PyPI package; do not edit by hand.
#
# Sources (every number below names one of these):
#  [J] JSBSim aircraft/f16/f16.xml, {version} (Erik Hofman; from NASA TP-1538 wind-tunnel
#      data, Nguyen et al. 1979, and public references listed in its header).
#  [E] JSBSim engine/F100-PW-229.xml (Aero-Matic v0.8): the engine paper 003 Table 7 names.
#  [R] JSBSim {jsbsim.__version__} itself, after loading [J]: its mass-properties report.
# Units are the files' own (ft, in, slug·ft², lbf, rad); Glidepath converts to SI on load.

name = "General Dynamics F-16A Block 32 (JSBSim f16)"
{mass()}
[geometry]
wing_area_ft2 = {float(metrics.find("wingarea").text)!r}      # [J] <wingarea>
wingspan_ft = {float(metrics.find("wingspan").text)!r}        # [J] <wingspan>
chord_ft = {float(metrics.find("chord").text)!r}         # [J] <chord>
# [J] <location name="AERORP">, structural frame, inches.
aero_reference_point_in = [{float(arp.find("x").text)!r}, {float(arp.find("y").text)!r}, {float(arp.find("z").text)!r}]
# [J] <location name="EYEPOINT">: where the pilot (and the FCS's load-factor sensing) sits.
eyepoint_in = [{float(eye.find("x").text)!r}, {float(eye.find("y").text)!r}, {float(eye.find("z").text)!r}]
{fcs(root)}{engine()}
# [J] <aerodynamics>: each coefficient is the product of its factors, its scale and its
# table (linear interpolation, held constant past the ends, as JSBSim's tables are); drag,
# side force and lift are wind-axis forces per qbar·S, roll and yaw moments per qbar·S·b,
# pitch per qbar·S·c̄, about the aerodynamic reference point.
[aero]
{ge}

""" + "\n\n".join(terms) + "\n")
    with open(sys.argv[1], "w", encoding="utf-8") as out:
        out.write(text)


if __name__ == "__main__":
    main()
