"""Physical parameters of an FSMS rig: dataclasses, TOML loading, validation, presets.

All values are SI (m, kg, Pa, s, rad).  A rig is described by a TOML file (see
``fsms params table1`` for a complete commented example) or by the name of a preset shipped
in ``fsms/presets``.  Validation collects every problem in one :class:`ParamsError` so a user
fixes a file in one pass.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import MISSING, dataclass, field, fields, replace
from importlib import resources
from pathlib import Path
from typing import Any

from ._deprecation import renamed_kwarg
from ._toml import parse_toml
from .errors import ParamsError

__all__ = [
    "ParamsWarning",
    "field_rule",
    "field_rules",
    "BASES",
    "FORMULATIONS",
    "Beam",
    "Link",
    "Lumped",
    "Macro",
    "ModelOptions",
    "Params",
    "Sensors",
    "Servo",
    "ParamsError",
    "list_presets",
    "load_params",
    "params_from_dict",
    "to_toml",
]

BASES = ("polynomial", "clamped-free", "junkins")
FORMULATIONS = ("full", "paper", "lumped")
MAX_MODES = 12
MAX_LINKS = 3


def _f(unit: str, doc: str, **kw: Any) -> Any:
    return field(metadata={"unit": unit, "doc": doc}, **kw)


# Rules used by validation: "pos" > 0, "nonneg" >= 0, "any" finite.
_RULES: dict[str, dict[str, str]] = {}


@dataclass(frozen=True)
class Beam:
    """Euler-Bernoulli cantilever clamped to the macro manipulator's tip."""

    length: float = _f("m", "beam length L_f")
    E: float = _f("Pa", "Young's modulus")
    I: float = _f("m^4", "second moment of area for bending in the horizontal plane")
    mass_per_length: float = _f("kg/m", "mass per unit length rho")
    thickness: float = _f("m", "thickness in the bending direction e_b (strain lever arm e_b/2)")
    width: float = _f("m", "width h_b (informative)", default=0.0)
    damping_ratio: float = _f("-", "modal viscous damping ratio of the bare beam's modes",
                              default=0.0)
    gauge_position: float = _f("m", "strain gauge distance from the clamp", default=0.0)

    @property
    def EI(self) -> float:
        return self.E * self.I

    @property
    def mass(self) -> float:
        return self.mass_per_length * self.length


_RULES["beam"] = {"length": "pos", "E": "pos", "I": "pos", "mass_per_length": "pos",
                  "thickness": "pos", "width": "nonneg", "damping_ratio": "nonneg",
                  "gauge_position": "nonneg"}


@dataclass(frozen=True)
class Link:
    """One rigid link of the planar micro manipulator."""

    length: float = _f("m", "joint-to-joint length")
    mass: float = _f("kg", "link mass")
    com: float = _f("m", "distance from the joint to the centre of mass (default length/2)",
                    default=float("nan"))
    inertia: float = _f("kg m^2", "inertia about the centre of mass (0 = point mass)",
                        default=0.0)

    def __post_init__(self) -> None:
        if isinstance(self.com, float) and math.isnan(self.com) and _is_number(self.length):
            object.__setattr__(self, "com", self.length / 2.0)


_RULES["link"] = {"length": "pos", "mass": "pos", "com": "nonneg", "inertia": "nonneg"}

# Plausibility of the physical values, SI: (refuse below, warn below, warn above, refuse
# above). Outside the outer pair no real rig exists (stiffer than diamond, a beam thinner
# than an atom) and the model's numbers overflow or vanish (E = 1e308 runs for ever,
# I = 1e-200 gives no modes), so the file is refused; between the pairs it is unusual for
# a lab rig and the loader warns. A zero (e.g. inertia = 0) is never judged here.
_LIMITS: dict[str, dict[str, tuple[float, float, float, float]]] = {
    "beam": {"length": (1e-4, 1e-2, 50.0, 1e4),
             "E": (1.0, 1e8, 1.2e12, 1e13),
             "I": (1e-30, 1e-16, 1e-3, 10.0),
             "mass_per_length": (1e-9, 1e-4, 1e4, 1e7),
             "thickness": (1e-9, 1e-5, 1.0, 100.0),
             "width": (1e-9, 1e-4, 10.0, 1e3),
             "damping_ratio": (0.0, 0.0, 1.0, 1e3),
             "gauge_position": (0.0, 0.0, 1e4, 1e4)},
    "link": {"length": (1e-4, 1e-3, 20.0, 1e4),
             "mass": (1e-9, 1e-4, 1e4, 1e7),
             "com": (0.0, 0.0, 20.0, 1e4),
             "inertia": (1e-30, 1e-12, 1e4, 1e7)},
}


class ParamsWarning(UserWarning):
    """A rig value that is possible but unusual for a lab rig (one line)."""


def _check_limits(kind: str, where: str, values: Any, problems: list[str]) -> None:
    """Refuse impossible and warn about implausible values of one section."""
    for name, (lo, lo_warn, hi_warn, hi) in _LIMITS[kind].items():
        v = getattr(values, name)
        if not _is_number(v) or v == 0:
            continue
        a = abs(v)
        if a < lo or a > hi:
            problems.append(f"{where}.{name} = {v:g} is not physically possible for a rig "
                            f"(expected {lo:g} .. {hi:g})")
        elif a < lo_warn or a > hi_warn:
            warnings.warn(f"{where}.{name} = {v:g} is unusual for a lab rig (expected "
                          f"{lo_warn:g} .. {hi_warn:g}); check the units (SI)",
                          ParamsWarning, stacklevel=4)


@dataclass(frozen=True)
class Macro:
    """Cylindrical (r, theta, z) macro manipulator carrying the beam clamp.

    Its motion is a prescribed input (see the simulation scenarios); only the geometry at
    rest is a parameter.  The beam points radially outward from the slew axis.
    """

    radius: float = _f("m", "distance from the slew axis to the beam clamp", default=0.0)


_RULES["macro"] = {"radius": "nonneg"}


@dataclass(frozen=True)
class ModelOptions:
    modes: int = _f("-", "number of assumed beam modes (1..12)", default=1)
    basis: str = _f("-", "admissible functions: polynomial | clamped-free | junkins (eq. 3)",
                    default="polynomial")
    formulation: str = _f("-", "full (exact planar kinematics) | paper (eqs. 2, 6-9 as "
                          "printed) | lumped (coefficients given in [lumped])", default="full")
    stiffening: bool = _f("-", "full: geometric (centrifugal) stiffening of the beam by the "
                          "base motion; false only for slow base motion (docs/model.md)",
                          default=True)


@dataclass(frozen=True)
class Lumped:
    """Coefficients of eq. 8 given directly (1 link, 1 mode), as printed in eqs. 17-18."""

    M_rr: float = _f("kg m^2", "joint inertia M_rr")
    M_rf: float = _f("kg m", "amplitude of the coupling M_rf = M_rf cos q_r")
    M_ff: float = _f("kg", "modal mass M_ff")
    K_ff: float = _f("N/m", "modal stiffness K_ff")
    b: float = _f("1/m", "input coefficient of the flexible equation (eq. 8 right side)",
                  default=0.0)
    psi_tip: float = _f("-", "shape function at the tip psi(L_f), tip displacement = psi q_f",
                        default=1.0)
    strain_per_q: float = _f("1/m", "strain at the gauge per unit modal coordinate (K_form)",
                             default=0.0)
    damping_ratio: float = _f("-", "viscous damping ratio of the flexible equation",
                              default=0.0)


_RULES["lumped"] = {"M_rr": "pos", "M_rf": "any", "M_ff": "pos", "K_ff": "pos", "b": "any",
                    "psi_tip": "any", "strain_per_q": "any", "damping_ratio": "nonneg"}

SERVO_MODES = ("velocity", "current")


@dataclass(frozen=True)
class Servo:
    """DC motor, gearbox and amplifier driving the first micro joint.

    Velocity mode: the amplifier voltage is e = K_v (V_a - K_tach qd_r) + K_v K_i int(...)
    (saturated at +-voltage_limit), the armature obeys L_a di/dt + R_a i + K_e eta qd_r = e,
    and the joint torque is eta * efficiency * K_t * i.  Current mode: i = K_a V_a.  The
    rotor's inertia and friction appear at the joint multiplied by eta^2.
    """

    mode: str = _f("-", "velocity (velocity loop on the joint rate) | current (torque amp)",
                   default="velocity")
    torque_constant: float = _f("N m/A", "motor torque constant K_t", default=0.05)
    back_emf: float = _f("V s/rad", "motor back-emf constant K_e", default=0.05)
    resistance: float = _f("ohm", "armature resistance R_a", default=2.0)
    inductance: float = _f("H", "armature inductance L_a (0: electrical dynamics neglected)",
                           default=0.0)
    rotor_inertia: float = _f("kg m^2", "rotor inertia J_m (motor side)", default=0.0)
    friction: float = _f("N m s/rad", "viscous friction b_m (motor side)", default=0.0)
    gear_ratio: float = _f("-", "gear ratio eta (motor rad per joint rad)", default=1.0)
    efficiency: float = _f("-", "gearbox efficiency (0 < efficiency <= 1)", default=1.0)
    velocity_gain: float = _f("V/V", "velocity-loop amplifier gain K_v", default=10.0)
    tach_gain: float = _f("V s/rad", "velocity feedback per joint rate K_tach", default=1.0)
    integral_gain: float = _f("1/s", "integral action K_i of the velocity loop (0: none)",
                              default=0.0)
    voltage_limit: float = _f("V", "amplifier saturation +-limit", default=24.0)
    current_gain: float = _f("A/V", "current-mode amplifier gain K_a", default=1.0)

    @property
    def reflected_inertia(self) -> float:
        return self.gear_ratio**2 * self.rotor_inertia

    @property
    def reflected_friction(self) -> float:
        return self.gear_ratio**2 * self.friction


_RULES["servo"] = {"torque_constant": "pos", "back_emf": "nonneg", "resistance": "pos",
                   "inductance": "nonneg", "rotor_inertia": "nonneg", "friction": "nonneg",
                   "gear_ratio": "pos", "efficiency": "pos", "velocity_gain": "pos",
                   "tach_gain": "pos", "integral_gain": "nonneg", "voltage_limit": "pos",
                   "current_gain": "pos"}

ACC_OUTPUTS = ("displacement", "acceleration")


@dataclass(frozen=True)
class Sensors:
    """Potentiometer, accelerometer chain, strain-gauge bridge and the ADC that reads them."""

    pot_gain: float = _f("V/rad", "potentiometer gain on joint 1", default=1.0)
    pot_offset: float = _f("V", "potentiometer offset", default=0.0)
    acc_output: str = _f("-", "displacement (charge amp + integrating preamp, as in the paper) "
                         "| acceleration", default="displacement")
    acc_gain: float = _f("V/m or V/(m/s^2)", "accelerometer chain gain at the beam tip "
                         "(per m above the high-pass in displacement mode)", default=100.0)
    acc_highpass_hz: float = _f("Hz", "high-pass corner of the charge amp / integrator",
                                default=0.5)
    gauge_gain: float = _f("V/strain", "bridge + amplifier gain on the strain at the gauge",
                           default=2000.0)
    adc_range: float = _f("V", "ADC input range +-adc_range (0: no clipping)", default=10.0)
    adc_bits: int = _f("-", "ADC resolution in bits (0: no quantization)", default=16)
    noise_pot: float = _f("V rms", "potentiometer noise", default=0.0)
    noise_acc: float = _f("V rms", "accelerometer channel noise", default=0.0)
    noise_gauge: float = _f("V rms", "strain channel noise", default=0.0)
    delay: float = _f("s", "transport delay of every channel", default=0.0)


_RULES["sensors"] = {"pot_gain": "any", "pot_offset": "any", "acc_gain": "any",
                     "acc_highpass_hz": "pos", "gauge_gain": "any", "adc_range": "nonneg",
                     "noise_pot": "nonneg", "noise_acc": "nonneg", "noise_gauge": "nonneg",
                     "delay": "nonneg"}


@dataclass(frozen=True)
class Params:
    """A complete rig description."""

    name: str = "custom"
    beam: Beam | None = None
    links: tuple[Link, ...] = ()
    macro: Macro = field(default_factory=Macro)
    model: ModelOptions = field(default_factory=ModelOptions)
    lumped: Lumped | None = None
    servo: Servo | None = None
    sensors: Sensors = field(default_factory=Sensors)
    description: str = ""

    @property
    def n_links(self) -> int:
        return 1 if self.model.formulation == "lumped" else len(self.links)

    def with_model(self, **changes: Any) -> Params:
        """Copy with some [model] options replaced (``None`` values are ignored):
        ``n_modes`` (the [model] table's ``modes``; ``modes=`` is its deprecated Python
        name), ``basis``, ``formulation``, ``stiffening``."""
        n_modes = renamed_kwarg(changes, "modes", "n_modes", changes.pop("n_modes", None),
                                "Params.with_model")
        if n_modes is not None:
            changes["modes"] = n_modes
        changes = {k: v for k, v in changes.items() if v is not None}
        if not changes:
            return self
        data = to_dict(self)
        data.setdefault("model", {}).update(changes)
        return params_from_dict(data, source=self.name)


# ---------------------------------------------------------------------------- loading


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _check_section(cls: type, data: Any, where: str, rules: dict[str, str],
                   problems: list[str]) -> Any:
    """Build dataclass ``cls`` from ``data``; append problems; return instance or None."""
    if not isinstance(data, dict):
        problems.append(f"{where} must be a table")
        return None
    known = {f.name: f for f in fields(cls)}
    for key in data:
        if key not in known:
            problems.append(f"unknown key '{where}.{key}'")
    kwargs: dict[str, Any] = {}
    ok = True
    for name, f in known.items():
        required = f.default is MISSING and f.default_factory is MISSING
        if name not in data:
            if required:
                problems.append(f"missing {where}.{name} [{f.metadata.get('unit', '')}]")
                ok = False
            continue
        value = data[name]
        rule = rules.get(name)
        if rule is None:  # string / int options are checked by the caller
            kwargs[name] = value
            continue
        if not _is_number(value):
            problems.append(f"{where}.{name} must be a number (got {value!r})")
            ok = False
            continue
        value = float(value)
        if not math.isfinite(value):
            problems.append(f"{where}.{name} must be finite (got {value})")
            ok = False
        elif rule == "pos" and value <= 0:
            problems.append(f"{where}.{name} must be > 0 (got {value:g})")
            ok = False
        elif rule == "nonneg" and value < 0:
            problems.append(f"{where}.{name} must be >= 0 (got {value:g})")
            ok = False
        kwargs[name] = value
    return cls(**kwargs) if ok else None


def params_from_dict(data: dict[str, Any], source: str = "<dict>") -> Params:
    """Validate a parsed TOML document and build :class:`Params`.

    Raises
    ------
    ParamsError
        Listing every unknown key, missing value and non-physical value at once.
    """
    problems: list[str] = []
    top_known = {"name", "description", "beam", "micro", "macro", "model", "lumped", "servo",
                 "sensors"}
    for key in data:
        if key not in top_known:
            problems.append(f"unknown key '{key}'")

    model_data = data.get("model", {})
    model = _check_section(ModelOptions, model_data, "model", {}, problems)
    if model is not None:
        if not isinstance(model.modes, int) or isinstance(model.modes, bool):
            problems.append(f"model.modes must be an integer (got {model.modes!r})")
        elif not 1 <= model.modes <= MAX_MODES:
            problems.append(f"model.modes must be between 1 and {MAX_MODES} (got {model.modes})")
        if model.basis not in BASES:
            problems.append(f"model.basis must be one of {', '.join(BASES)} (got {model.basis!r})")
        if model.formulation not in FORMULATIONS:
            problems.append(f"model.formulation must be one of {', '.join(FORMULATIONS)} "
                            f"(got {model.formulation!r})")
        if not isinstance(model.stiffening, bool):
            problems.append(f"model.stiffening must be true or false (got {model.stiffening!r})")
    formulation = model.formulation if model is not None else "full"
    lumped_model = formulation == "lumped"

    beam = None
    if "beam" in data:
        beam = _check_section(Beam, data["beam"], "beam", _RULES["beam"], problems)
        if beam is not None:
            _check_limits("beam", "beam", beam, problems)
    elif not lumped_model:
        problems.append("missing [beam] section")

    links: list[Link] = []
    micro = data.get("micro")
    if micro is None:
        if not lumped_model:
            problems.append("missing [[micro.links]] (1 to 3 links)")
    elif not isinstance(micro, dict):
        problems.append("micro must be a table with a 'links' array")
    else:
        for key in micro:
            if key != "links":
                problems.append(f"unknown key 'micro.{key}'")
        raw_links = micro.get("links", [])
        if not isinstance(raw_links, list):
            problems.append("micro.links must be an array of tables")
            raw_links = []
        if not lumped_model and not 1 <= len(raw_links) <= MAX_LINKS:
            problems.append(f"micro.links must have 1 to {MAX_LINKS} links (got {len(raw_links)})")
        for i, raw in enumerate(raw_links):
            link = _check_section(Link, raw, f"micro.links[{i}]", _RULES["link"], problems)
            if link is not None:
                _check_limits("link", f"micro.links[{i}]", link, problems)
                links.append(link)

    macro = Macro()
    if "macro" in data:
        macro = _check_section(Macro, data["macro"], "macro", _RULES["macro"], problems)

    lumped = None
    if "lumped" in data:
        lumped = _check_section(Lumped, data["lumped"], "lumped", _RULES["lumped"], problems)
    elif lumped_model:
        problems.append("formulation 'lumped' needs a [lumped] section")

    servo = None
    if "servo" in data:
        servo = _check_section(Servo, data["servo"], "servo", _RULES["servo"], problems)
        if servo is not None:
            if servo.mode not in SERVO_MODES:
                problems.append(f"servo.mode must be one of {', '.join(SERVO_MODES)} "
                                f"(got {servo.mode!r})")
            if servo.efficiency > 1:
                problems.append(f"servo.efficiency must be <= 1 (got {servo.efficiency:g})")
    sensors = Sensors()
    if "sensors" in data:
        sensors = _check_section(Sensors, data["sensors"], "sensors", _RULES["sensors"],
                                 problems)
        if sensors is not None:
            if sensors.acc_output not in ACC_OUTPUTS:
                problems.append(f"sensors.acc_output must be one of {', '.join(ACC_OUTPUTS)} "
                                f"(got {sensors.acc_output!r})")
            bits = sensors.adc_bits
            if not isinstance(bits, int) or isinstance(bits, bool) or not 0 <= bits <= 32:
                problems.append(f"sensors.adc_bits must be an integer 0..32 (got {bits!r})")

    if model is not None and formulation == "paper" and len(links) > 1:
        problems.append("formulation 'paper' describes exactly 1 link "
                        f"(got {len(links)}); use formulation = 'full'")
    if model is not None and lumped_model and model.modes != 1:
        problems.append("formulation 'lumped' has exactly 1 mode (model.modes = 1)")
    if beam is not None and beam.gauge_position > beam.length:
        problems.append(f"beam.gauge_position must lie on the beam, 0..{beam.length:g} m "
                        f"(got {beam.gauge_position:g})")
    for i, link in enumerate(links):
        if link.com > link.length:
            problems.append(f"micro.links[{i}].com must be <= its length {link.length:g} m "
                            f"(got {link.com:g})")
    name = data.get("name", Path(source).stem if source else "custom")
    if not isinstance(name, str):
        problems.append("name must be a string")
    description = data.get("description", "")
    if not isinstance(description, str):
        problems.append("description must be a string")

    if problems:
        raise ParamsError(f"{source}: " + "; ".join(problems))
    return Params(name=name, beam=beam, links=tuple(links), macro=macro, model=model,
                  lumped=lumped, servo=servo, sensors=sensors, description=description)


def _preset_dir() -> Any:
    return resources.files("fsms") / "presets"


def list_presets() -> dict[str, str]:
    """Preset names with their one-line descriptions."""
    out = {}
    for entry in sorted(_preset_dir().iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".toml"):
            data = parse_toml(entry.read_text(encoding="utf-8"), entry.name, ParamsError)
            out[entry.name[:-5]] = data.get("description", "")
    return out


def load_params(source: str | Path) -> Params:
    """Load a preset by name, or a TOML file by path.

    Raises
    ------
    ParamsError
        Unknown preset, unreadable file, TOML syntax error or invalid values.
    """
    src = str(source)
    path = Path(src)
    if path.suffix == ".toml" or path.exists() or "/" in src or "\\" in src:
        if not path.is_file():
            raise ParamsError(f"parameter file not found: {src}")
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ParamsError(f"cannot read {src}: {exc}") from None
    else:
        entry = _preset_dir() / f"{src}.toml"
        if not entry.is_file():
            raise ParamsError(f"unknown preset '{src}' (presets: {', '.join(list_presets())}; "
                              "or give a path to a .toml file)")
        text = entry.read_text(encoding="utf-8")
    return params_from_dict(parse_toml(text, src, ParamsError), source=src)


# ---------------------------------------------------------------------------- writing


def to_dict(p: Params) -> dict[str, Any]:
    """Plain-dict form (the inverse of :func:`params_from_dict`)."""
    out: dict[str, Any] = {"name": p.name}
    if p.description:
        out["description"] = p.description
    if p.beam is not None:
        out["beam"] = {f.name: getattr(p.beam, f.name) for f in fields(Beam)}
    if p.links:
        out["micro"] = {"links": [{f.name: getattr(lk, f.name) for f in fields(Link)}
                                  for lk in p.links]}
    out["macro"] = {f.name: getattr(p.macro, f.name) for f in fields(Macro)}
    out["model"] = {f.name: getattr(p.model, f.name) for f in fields(ModelOptions)}
    if p.lumped is not None:
        out["lumped"] = {f.name: getattr(p.lumped, f.name) for f in fields(Lumped)}
    if p.servo is not None:
        out["servo"] = {f.name: getattr(p.servo, f.name) for f in fields(Servo)}
    out["sensors"] = {f.name: getattr(p.sensors, f.name) for f in fields(Sensors)}
    return out


def _toml_value(v: Any) -> str:
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    return repr(float(v))


def _toml_table(header: str, obj: Any, cls: type) -> list[str]:
    lines = [header]
    for f in fields(cls):
        value = _toml_value(getattr(obj, f.name))
        comment = f"# [{f.metadata['unit']}] {f.metadata['doc']}"
        lines.append(f"{f.name} = {value}".ljust(34) + comment)
    return lines


def to_toml(p: Params) -> str:
    """A complete, commented TOML document that :func:`load_params` reads back unchanged."""
    lines = [f"# fsms rig description '{p.name}' (SI units)", f"name = {_toml_value(p.name)}"]
    if p.description:
        lines.append(f"description = {_toml_value(p.description)}")
    lines.append("")
    if p.beam is not None:
        lines += _toml_table("[beam]  # cantilever clamped to the macro manipulator's tip",
                             p.beam, Beam) + [""]
    for i, link in enumerate(p.links):
        head = "[[micro.links]]  # planar serial chain, 1 to 3 links"
        lines += _toml_table(head + (f"; link {i + 1}" if i else ""), link, Link) + [""]
    lines += _toml_table("[macro]  # cylindrical (r, theta, z) base; its motion is an input",
                         p.macro, Macro) + [""]
    lines += _toml_table("[model]", p.model, ModelOptions) + [""]
    if p.lumped is not None:
        lines += _toml_table("[lumped]  # eq. 8 coefficients given directly", p.lumped,
                             Lumped) + [""]
    if p.servo is not None:
        lines += _toml_table("[servo]  # DC motor, gearbox and amplifier on joint 1", p.servo,
                             Servo) + [""]
    lines += _toml_table("[sensors]  # signal chain to the ADC", p.sensors, Sensors) + [""]
    return "\n".join(lines)


def replace_beam(p: Params, **changes: Any) -> Params:
    """Copy with some beam values replaced (used by studies and tests)."""
    if p.beam is None:
        raise ParamsError("this rig has no [beam] section")
    return replace(p, beam=replace(p.beam, **changes))


def field_rule(section: str, name: str) -> str:
    """The validation rule of field ``name`` of section ``section`` ("beam", "link",
    "macro", "lumped", "servo", "sensors"): "pos" (> 0), "nonneg" (>= 0) or "any" (finite)."""
    return _RULES[section][name]


def field_rules() -> dict[str, dict[str, str]]:
    """Every section's fields and their validation rules (a copy; see :func:`field_rule`)."""
    return {k: dict(v) for k, v in _RULES.items()}
