"""FMUs that carcosim did not write, for testing the validator: tests/data/foreign/foreign.c compiled here with cc
against the FMI 2.0 or 3.0 headers that fmpy ships, under a model description written here, in a zip.

``build(folder, name, ...)`` chooses the FMI version, the interfaces declared (co-simulation, model exchange), the
misbehaviour compiled in (a C macro of foreign.c) and an edit of the model description text (to plant the
errors a validator must find). Functions foreign.c does not define are generated as stubs that return an error,
so that every function of the interface is exported, as the standard requires.
"""

from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

import fmpy

SRC = Path(__file__).parent / "data" / "foreign" / "foreign.c"
HEADERS = Path(fmpy.__file__).parent / "c-code"

FMI2_VARIABLES = """\
    <ScalarVariable name="x" valueReference="0" causality="output" variability="continuous" initial="exact">
      <Real start="0"/></ScalarVariable>
    <ScalarVariable name="u" valueReference="1" causality="input" variability="continuous"><Real start="1"/>
      </ScalarVariable>
    <ScalarVariable name="count" valueReference="2" causality="output" variability="discrete" initial="exact">
      <Integer start="0"/></ScalarVariable>
    <ScalarVariable name="positive" valueReference="3" causality="output" variability="discrete" initial="exact">
      <Boolean start="false"/></ScalarVariable>
    <ScalarVariable name="label" valueReference="4" causality="output" variability="discrete" initial="exact">
      <String start="ok"/></ScalarVariable>
    <ScalarVariable name="k" valueReference="5" causality="parameter" variability="fixed"><Real start="1"/>
      </ScalarVariable>
    <ScalarVariable name="der(x)" valueReference="6" causality="local" variability="continuous">
      <Real derivative="1"/></ScalarVariable>
"""
FMI2_STRUCTURE_CS = """\
    <Outputs><Unknown index="1"/><Unknown index="3"/><Unknown index="4"/><Unknown index="5"/></Outputs>
"""
FMI2_STRUCTURE_ME = """\
    <Outputs><Unknown index="1"/><Unknown index="3"/><Unknown index="4"/><Unknown index="5"/></Outputs>
    <Derivatives><Unknown index="7" dependencies="2 6"/></Derivatives>
    <InitialUnknowns><Unknown index="7" dependencies="2 6"/></InitialUnknowns>
"""

FMI3_VARIABLES = """\
    <Float64 name="time" valueReference="999" causality="independent" variability="continuous"/>
    <Float64 name="x" valueReference="0" causality="output" variability="continuous" initial="exact" start="0"/>
    <Float64 name="u" valueReference="1" causality="input" variability="continuous" start="1"/>
    <Int32 name="count" valueReference="2" causality="output" variability="discrete" initial="exact" start="0"/>
    <Boolean name="positive" valueReference="3" causality="output" variability="discrete" initial="exact"
      start="false"/>
    <String name="label" valueReference="4" causality="output" variability="discrete" initial="exact">
      <Start value="ok"/></String>
    <Float64 name="k" valueReference="5" causality="parameter" variability="fixed" start="1"/>
"""
FMI3_STRUCTURE = """\
    <Output valueReference="0"/><Output valueReference="2"/><Output valueReference="3"/>
    <Output valueReference="4"/>
"""


def model_description(name: str, fmi: int = 2, interfaces=("cs",), experiment: str | None = None) -> str:
    """The model description of an FMU of foreign.c called ``name`` (its modelIdentifier too)."""
    exp = experiment if experiment is not None else '<DefaultExperiment startTime="0" stopTime="0.1" stepSize="0.01"/>'
    if fmi == 3:
        return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0" modelName="{name}" '
                f'instantiationToken="{{0d1c5fa4-0000-4000-8000-{abs(hash(name)) % 10**12:012d}}}">\n'
                f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>\n'
                f'  {exp}\n  <ModelVariables>\n{FMI3_VARIABLES}  </ModelVariables>\n'
                f'  <ModelStructure>\n{FMI3_STRUCTURE}  </ModelStructure>\n</fmiModelDescription>\n')
    blocks = ""
    if "cs" in interfaces:
        blocks += f'  <CoSimulation modelIdentifier="{name}" canHandleVariableCommunicationStepSize="true"/>\n'
    if "me" in interfaces:
        blocks += f'  <ModelExchange modelIdentifier="{name}"/>\n'
    structure = FMI2_STRUCTURE_ME if "me" in interfaces else FMI2_STRUCTURE_CS
    states = ' numberOfEventIndicators="0"'
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="{name}" '
            f'guid="{{0d1c5fa4-0000-4000-8000-{abs(hash(name)) % 10**12:012d}}}"{states}>\n{blocks}'
            f'  {exp}\n  <ModelVariables>\n{FMI2_VARIABLES}  </ModelVariables>\n'
            f'  <ModelStructure>\n{structure}  </ModelStructure>\n</fmiModelDescription>\n')


def _stubs(fmi: int, defined: set) -> str:
    """C stubs (returning fmi2Error / fmi3Error) for every function of the standard's header not defined."""
    header = (HEADERS / f"fmi{fmi}Functions.h").read_text()
    names = re.findall(rf"FMI{fmi}_Export\s+fmi{fmi}\w+TYPE\s+(fmi{fmi}\w+);", header)
    return "".join(f'__attribute__((visibility("default"))) int {n}(void) {{ return 3; }}\n'
                   for n in names if n not in defined)


def build(folder, name: str, fmi: int = 2, interfaces=("cs",), defines=(), edit=None, experiment=None,
          binary: bool = True, sources: bool = False, source: Path = SRC, description: str | None = None,
          omit=()) -> Path:
    """Build ``folder/NAME.fmu`` (see the module's documentation) and return its path; ``source`` and
    ``description`` (the model description's text) build another C file than foreign.c; ``omit`` names functions
    the binary does not export (no stub for them)."""
    folder = Path(folder)
    work = folder / f"{name}-work"
    work.mkdir(parents=True, exist_ok=True)
    text = source.read_text()
    defined = set(re.findall(rf"^\S.*?\b(fmi{fmi}\w+)\(", text, re.M))
    (work / "stubs.c").write_text(_stubs(fmi, defined | set(omit)))
    md = description if description is not None else model_description(name, fmi, interfaces, experiment)
    if edit is not None:
        md = edit(md)
    members = {"modelDescription.xml": md.encode()}
    if binary:
        so = work / f"{name}.so"
        flags = ["-DFMI3"] if fmi == 3 else []
        flags += [f"-D{d}" for d in defines]
        subprocess.run(["cc", "-shared", "-fPIC", "-O1", "-std=c99", f"-I{HEADERS}", *flags, "-o", str(so),
                        str(source), str(work / "stubs.c"), "-lm"], check=True)
        platform = "x86_64-linux" if fmi == 3 else "linux64"
        members[f"binaries/{platform}/{name}.so"] = so.read_bytes()
    if sources:
        members[f"sources/{source.name}"] = text.encode()
        members["sources/stubs.c"] = (work / "stubs.c").read_bytes()
    fmu = folder / f"{name}.fmu"
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for member, data in members.items():
            z.writestr(member, data)
    return fmu


def many_outputs(n: int):
    """An edit of an FMI 2.0 co-simulation model description (for -DMANY_OUTPUTS): ``n`` more Real outputs
    y0 ... y<n-1>, value references 100 on, each in the ModelStructure's Outputs."""
    def edit(md: str) -> str:
        first = md.count("<ScalarVariable ") + 1
        variables = "".join(f'    <ScalarVariable name="y{k}" valueReference="{100 + k}" causality="output" '
                            'variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>\n'
                            for k in range(n))
        unknowns = "".join(f'<Unknown index="{first + k}"/>' for k in range(n))
        return md.replace("  </ModelVariables>", variables + "  </ModelVariables>").replace(
            "</Outputs>", unknowns + "</Outputs>")
    return edit


def outputs_on_states_only(md: str) -> str:
    """An edit for :func:`build`: every output declared to depend on no input (``dependencies=""``, FMI 2.0
    Unknown or FMI 3.0 Output), so that a loop of instances has an evaluation order. True of foreign.c: x, count,
    positive and label are functions of its state."""
    md = re.sub(r'<Unknown index="(\d+)"/>', r'<Unknown index="\1" dependencies=""/>', md)
    return re.sub(r'<Output valueReference="(\d+)"/>', r'<Output valueReference="\1" dependencies=""/>', md)


def with_states(md: str) -> str:
    """An edit for :func:`build` with -DSTATES: the co-simulation interface declares that it gets, sets and
    serializes its state (FMI 2.0's attribute names, or FMI 3.0's)."""
    fmi3 = 'fmiVersion="3.0"' in md
    attrs = ('canGetAndSetFMUState="true" canSerializeFMUState="true"' if fmi3 else
             'canGetAndSetFMUstate="true" canSerializeFMUstate="true"')
    return md.replace("<CoSimulation ", f"<CoSimulation {attrs} ", 1)


def gain(md: str) -> str:
    """An edit for :func:`build` with -DGAIN: x declared to depend on the input u (FMI 2.0: Unknown index 1 on
    variable 2; FMI 3.0: Output 0 on valueReference 1), the other outputs on nothing."""
    md = outputs_on_states_only(md)
    md = md.replace('<Unknown index="1" dependencies=""/>', '<Unknown index="1" dependencies="2"/>')
    return md.replace('<Output valueReference="0" dependencies=""/>', '<Output valueReference="0" dependencies="1"/>')


def ssp(folder, name: str, fmu: Path, connections=(("a", "x", "b", "u"), ("b", "x", "a", "u")),
        extra_connector: str = "", inline: bool = True) -> Path:
    """An SSP 1.0 system of two instances ``a`` and ``b`` of ``fmu`` in a loop (each one's x drives the other's u;
    fmpy's simulate_ssp needs every input connected), written by hand, not by carcosim's writer: ``b``'s parameter
    ``k`` bound inline (an ssv:ParameterSet inside ssd:ParameterBinding) or from an .ssv file;
    ``extra_connector`` is added to ``b``'s connectors as written."""
    lines = "\n".join(f'      <ssd:Connection startElement="{s}" startConnector="{sc}" endElement="{e}" '
                      f'endConnector="{ec}"/>' for s, sc, e, ec in connections)
    connectors = ('<ssd:Connector name="x" kind="output"><ssc:Real/></ssd:Connector>'
                  '<ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>')
    ssv = ('<ssv:ParameterSet xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
           'version="1.0" name="set"><ssv:Parameters><ssv:Parameter name="k"><ssv:Real value="2.5"/>'
           '</ssv:Parameter></ssv:Parameters></ssv:ParameterSet>')
    binding = (f"<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>{ssv}</ssd:ParameterValues>"
               "</ssd:ParameterBinding></ssd:ParameterBindings>" if inline else
               '<ssd:ParameterBindings><ssd:ParameterBinding source="resources/b.ssv"/></ssd:ParameterBindings>')
    ssd = f"""<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" version="1.0" name="{name}">
  <ssd:System name="{name}">
    <ssd:Elements>
      <ssd:Component name="a" source="resources/{fmu.name}"><ssd:Connectors>{connectors}</ssd:Connectors>
      </ssd:Component>
      <ssd:Component name="b" source="resources/{fmu.name}"><ssd:Connectors>{connectors}{extra_connector}
      </ssd:Connectors>{binding}</ssd:Component>
    </ssd:Elements>
    <ssd:Connections>
{lines}
    </ssd:Connections>
  </ssd:System>
  <ssd:DefaultExperiment startTime="0" stopTime="0.1"/>
</ssd:SystemStructureDescription>
"""
    path = Path(folder) / f"{name}.ssp"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
        z.writestr("SystemStructure.ssd", ssd)
        z.writestr(f"resources/{fmu.name}", fmu.read_bytes())
        if not inline:
            z.writestr("resources/b.ssv", '<?xml version="1.0" encoding="UTF-8"?>\n' + ssv)
    return path


CAR = Path(__file__).parent / "data" / "car" / "car.c"


def car_description(name: str, fmi: int = 2) -> str:
    """The model description of tests/data/car/car.c: its names, its units (degrees), no direct feed-through."""
    variables = [("px", 0, "output", "m"), ("py", 1, "output", "m"), ("heading", 2, "output", "deg"),
                 ("steer", 3, "output", "deg"), ("speed", 4, "input", "m/s"), ("steer_rate", 5, "input", "deg/s"),
                 ("wheelbase", 6, "parameter", "m"), ("px0", 7, "parameter", "m"), ("py0", 8, "parameter", "m"),
                 ("heading0", 9, "parameter", "deg"), ("steer0", 10, "parameter", "deg")]
    starts = {"wheelbase": "1", "speed": "0", "steer_rate": "0"}
    units = {"m": 'm="1"', "deg": 'rad="1" factor="0.017453292519943295"', "m/s": 'm="1" s="-1"',
             "deg/s": 'rad="1" s="-1" factor="0.017453292519943295"'}
    unit_defs = "".join(f'<Unit name="{u}"><BaseUnit {b}/></Unit>' for u, b in units.items())
    guid = f"{{7a3c0e55-0000-4000-8000-{abs(hash(name)) % 10**12:012d}}}"
    if fmi == 3:
        rows = []
        for n, vr, causality, unit in variables:
            extra = ' variability="fixed"' if causality == "parameter" else ""
            init = ' initial="calculated"' if causality == "output" else f' start="{starts.get(n, "0")}"'
            rows.append(f'<Float64 name="{n}" valueReference="{vr}" causality="{causality}"{extra}{init} '
                        f'unit="{unit}"/>')
        outputs = "".join(f'<Output valueReference="{vr}" dependencies=""/>' for _n, vr, c, _u in variables
                          if c == "output")
        outputs += "".join(f'<InitialUnknown valueReference="{vr}"/>' for _n, vr, c, _u in variables
                           if c == "output")
        return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0" modelName="{name}" '
                f'instantiationToken="{guid}">\n<CoSimulation modelIdentifier="{name}" '
                f'canHandleVariableCommunicationStepSize="true"/>\n<UnitDefinitions>{unit_defs}</UnitDefinitions>\n'
                '<ModelVariables><Float64 name="time" valueReference="999" causality="independent" '
                f'variability="continuous"/>{"".join(rows)}</ModelVariables>\n<ModelStructure>{outputs}'
                '</ModelStructure>\n</fmiModelDescription>\n')
    rows = []
    for n, vr, causality, unit in variables:
        extra = ' variability="fixed"' if causality == "parameter" else ""
        init = ' initial="calculated"' if causality == "output" else ""
        start = "" if causality == "output" else f' start="{starts.get(n, "0")}"'
        rows.append(f'<ScalarVariable name="{n}" valueReference="{vr}" causality="{causality}"{extra}{init}>'
                    f'<Real unit="{unit}"{start}/></ScalarVariable>')
    outputs = "".join(f'<Unknown index="{k + 1}" dependencies=""/>' for k, (_n, _vr, c, _u) in enumerate(variables)
                      if c == "output")
    outputs += "</Outputs><InitialUnknowns>" + "".join(
        f'<Unknown index="{k + 1}"/>' for k, (_n, _vr, c, _u) in enumerate(variables) if c == "output")
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="{name}" '
            f'guid="{guid}" numberOfEventIndicators="0">\n<CoSimulation modelIdentifier="{name}" '
            f'canHandleVariableCommunicationStepSize="true"/>\n<UnitDefinitions>{unit_defs}</UnitDefinitions>\n'
            f'<ModelVariables>{"".join(rows)}</ModelVariables>\n<ModelStructure><Outputs>{outputs}'
            '</InitialUnknowns></ModelStructure>\n</fmiModelDescription>\n')


def car(folder, name: str = "Car", fmi: int = 2) -> Path:
    """tests/data/car/car.c built as ``folder/NAME.fmu``."""
    return build(folder, name, fmi=fmi, source=CAR, description=car_description(name, fmi))


TYPED = Path(__file__).parent / "data" / "typed" / "typed.c"


def typed_description(name: str, fmi: int = 2) -> str:
    """The model description of tests/data/typed/typed.c: Integer and Boolean inputs and outputs."""
    variables = [("ticks", 0, "output", "Integer"), ("tock", 1, "output", "Boolean"), ("total", 2, "output", "Integer"),
                 ("odd", 3, "output", "Boolean"), ("n", 4, "input", "Integer"), ("enable", 5, "input", "Boolean")]
    starts = {"n": "1", "enable": "true"}
    guid = f"{{5b1d2c66-0000-4000-8000-{abs(hash(name)) % 10**12:012d}}}"
    if fmi == 3:
        def start3(n, c, t):
            if c == "input":
                return f' start="{starts[n]}"'
            return f' initial="exact" start="{"false" if t == "Boolean" else "0"}"'
        rows = "".join(f'<{"Int32" if t == "Integer" else t} name="{n}" valueReference="{vr}" causality="{c}" '
                       f'variability="discrete"{start3(n, c, t)}/>' for n, vr, c, t in variables)
        structure = "".join(f'<Output valueReference="{vr}" dependencies=""/>' for _n, vr, c, _t in variables
                            if c == "output")
        return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="3.0" modelName="{name}" '
                f'instantiationToken="{guid}">\n<CoSimulation modelIdentifier="{name}"/>\n<ModelVariables>'
                '<Float64 name="time" valueReference="999" causality="independent" variability="continuous"/>'
                f'{rows}</ModelVariables>\n<ModelStructure>{structure}</ModelStructure>\n</fmiModelDescription>\n')
    rows = "".join(
        f'<ScalarVariable name="{n}" valueReference="{vr}" causality="{c}" variability="discrete"'
        f'{" initial=" + chr(34) + "exact" + chr(34) if c == "output" else ""}>'
        f'<{t} start="{starts.get(n, "false" if t == "Boolean" else "0")}"/></ScalarVariable>'
        for n, vr, c, t in variables)
    structure = "".join(f'<Unknown index="{k + 1}" dependencies=""/>' for k, (_n, _vr, c, _t) in enumerate(variables)
                        if c == "output")
    return (f'<?xml version="1.0" encoding="UTF-8"?>\n<fmiModelDescription fmiVersion="2.0" modelName="{name}" '
            f'guid="{guid}" numberOfEventIndicators="0">\n<CoSimulation modelIdentifier="{name}"/>\n'
            f'<ModelVariables>{rows}</ModelVariables>\n<ModelStructure><Outputs>{structure}</Outputs>'
            '</ModelStructure>\n</fmiModelDescription>\n')


def typed(folder, name: str = "Typed", fmi: int = 2) -> Path:
    """tests/data/typed/typed.c built as ``folder/NAME.fmu``."""
    return build(folder, name, fmi=fmi, source=TYPED, description=typed_description(name, fmi))
