"""SSP packages as other masters write them (OMSimulator, libcosim shapes), hand-written here from XML text:
system-level parameter bindings (inline, .ssv, .ssm), nested systems with system connectors and parameter
connections, through `cosim run` and `cosim validate`; each against a value computed by hand from
y = k * u + offset (tests/fmus/gain)."""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from cosim.cli import main
from cosim.core.errors import ConfigError
from cosim.formats.ssp_import import export_ssp, load_ssp

HEAD = """<?xml version="1.0" encoding="UTF-8"?>
<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"
    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"
    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"
    xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping"
    xmlns:oms="https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
    name="foreign" version="1.0">
"""
TAIL = """  <ssd:DefaultExperiment startTime="0.0" stopTime="1.0">
    <ssd:Annotations>
      <ssc:Annotation type="org.openmodelica"><oms:Annotations><oms:SimulationInformation
        resultFile="x_res.mat" loggingInterval="0.0"/></oms:Annotations></ssc:Annotation>
    </ssd:Annotations>
  </ssd:DefaultExperiment>
</ssd:SystemStructureDescription>
"""
GAIN = """<ssd:Component name="{name}" type="application/x-fmu-sharedlibrary" source="resources/gain.fmu">
  <ssd:Connectors>
    <ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>
    <ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>
    <ssd:Connector name="k" kind="parameter"><ssc:Real/></ssd:Connector>
  </ssd:Connectors>
  <ssd:ElementGeometry x1="10" y1="10" x2="30" y2="30"/>
  {extra}
</ssd:Component>
"""


def ssv(*params: tuple[str, str, str], name: str = "parameters", root: bool = False) -> str:
    ns = ' xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"' if root else ""
    body = "".join(f'<ssv:Parameter name="{n}"><ssv:{t} value="{v}"/></ssv:Parameter>' for n, t, v in params)
    return f'<ssv:ParameterSet{ns} version="1.0" name="{name}"><ssv:Parameters>{body}</ssv:Parameters></ssv:ParameterSet>'


def gain(name: str, extra: str = "") -> str:
    return GAIN.format(name=name, extra=extra)


def inline(*params: tuple[str, str, str], mapping: str = "") -> str:
    return (f"<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>{ssv(*params)}</ssd:ParameterValues>"
            f"{mapping}</ssd:ParameterBinding></ssd:ParameterBindings>")


@pytest.fixture
def package(tmp_path, build_test_fmu):
    """package(ssd_text, name, extra files) -> the .ssp holding them and resources/gain.fmu."""
    def make(ssd: str, name: str = "x.ssp", files: dict[str, str] | None = None, fmu: Path | None = None) -> Path:
        path = tmp_path / name
        with zipfile.ZipFile(path, "w") as zf:
            zf.writestr("SystemStructure.ssd", ssd)
            for arc, text in (files or {}).items():
                zf.writestr(arc, text)
            zf.write(fmu or build_test_fmu("gain", "2.0"), "resources/gain.fmu")
        return path
    return make


def cli_run(ssp: Path, *options: str) -> pd.DataFrame:
    out = ssp.with_suffix(".csv")
    assert main(["validate", str(ssp), *[o for o in options if o == "--no-validate"]]) == 0
    assert main(["run", str(ssp), "-o", str(out), "--quiet", *options]) == 0
    return pd.read_csv(out)


# item 2: bindings on the system itself ---------------------------------------------------------------------
SYSTEM_BOUND = HEAD + """  <ssd:System name="Root">
    {bindings}
    <ssd:Elements>""" + gain("Gain1") + """</ssd:Elements>
  </ssd:System>
""" + TAIL


@pytest.mark.parametrize("shape", ["inline", "ssv", "ssv+ssm", "inline+inline-ssm", "prefix"])
def test_system_level_bindings_are_applied(package, shape):
    """OMSimulator writes the gain system's values on <ssd:System>: Gain1.k = 13, Gain1.u = 14, so y = 182."""
    files = {}
    if shape == "inline":
        bindings = inline(("Gain1.k", "Real", "13"), ("Gain1.u", "Real", "14"))
    elif shape == "ssv":
        files["resources/Root.ssv"] = ssv(("Gain1.k", "Real", "13"), ("Gain1.u", "Real", "14"), root=True)
        bindings = ('<ssd:ParameterBindings><ssd:ParameterBinding source="resources/Root.ssv"/>'
                    "</ssd:ParameterBindings>")
    elif shape == "ssv+ssm":      # the .ssm renames the set's names and scales one: 7 * 2 = 14
        files["resources/Root.ssv"] = ssv(("gain", "Real", "13"), ("input", "Real", "7"), root=True)
        files["resources/Root.ssm"] = (
            '<ssm:ParameterMapping xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" '
            'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0">'
            '<ssm:MappingEntry source="gain" target="Gain1.k"/>'
            '<ssm:MappingEntry source="input" target="Gain1.u"><ssc:LinearTransformation factor="2.0"/>'
            "</ssm:MappingEntry></ssm:ParameterMapping>")
        bindings = ('<ssd:ParameterBindings><ssd:ParameterBinding source="resources/Root.ssv">'
                    '<ssd:ParameterMapping source="resources/Root.ssm"/></ssd:ParameterBinding>'
                    "</ssd:ParameterBindings>")
    elif shape == "prefix":        # one gain's parameter set, bound to Gain1 on the system by its prefix
        bindings = inline(("k", "Real", "13"), ("u", "Real", "14")).replace(
            "<ssd:ParameterBinding>", '<ssd:ParameterBinding prefix="Gain1.">')
    else:                          # an inline ssm: 'in' is mapped (2 * 5 + 4 = 14), Gain1.k keeps its name
        mapping = ('<ssd:ParameterMapping><ssm:ParameterMapping version="1.0">'
                   '<ssm:MappingEntry source="in" target="Gain1.u"><ssc:LinearTransformation factor="2.0" '
                   'offset="4.0"/></ssm:MappingEntry></ssm:ParameterMapping></ssd:ParameterMapping>')
        bindings = inline(("Gain1.k", "Real", "13"), ("in", "Real", "5"), mapping=mapping)
    df = cli_run(package(SYSTEM_BOUND.format(bindings=bindings), files=files))
    np.testing.assert_array_equal(df["Gain1.y"], 13.0 * 14.0)


def test_component_binding_with_ssm_and_outer_precedence(package):
    """A component's .ssv through an .ssm (k = 3 * 1.5 + 0.5 = 5), and the system's binding of Gain1.offset
    overriding the component's own (the outer level wins): y = 5 * 2 + 7 = 17."""
    files = {"resources/g.ssv": ssv(("gain", "Real", "3"), ("offset", "Real", "100"), ("u", "Real", "2"), root=True),
             "resources/g.ssm": '<ssm:ParameterMapping xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping" xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" version="1.0"><ssm:MappingEntry source="gain" target="k"><ssc:LinearTransformation factor="1.5" offset="0.5"/></ssm:MappingEntry></ssm:ParameterMapping>'}
    comp = gain("Gain1", '<ssd:ParameterBindings><ssd:ParameterBinding source="resources/g.ssv">'
                         '<ssd:ParameterMapping source="resources/g.ssm"/></ssd:ParameterBinding>'
                         '</ssd:ParameterBindings>')
    ssd = HEAD + f'<ssd:System name="Root">{inline(("Gain1.offset", "Real", "7"))}<ssd:Elements>{comp}' \
        "</ssd:Elements></ssd:System>" + TAIL
    ssp = package(ssd, files=files)
    assert load_ssp(ssp).components["Gain1"].parameters == {"k": 5.0, "offset": 7.0, "u": 2.0}
    np.testing.assert_array_equal(cli_run(ssp)["Gain1.y"], 17.0)


# item 5: nested systems, system connectors, parameter connections -------------------------------------------
NESTED = HEAD + """  <ssd:System name="Root">
    <ssd:Connectors>
      <ssd:Connector name="level" kind="parameter"><ssc:Real/></ssd:Connector>
      <ssd:Connector name="result" kind="output"><ssc:Real/></ssd:Connector>
    </ssd:Connectors>
    """ + inline(("level", "Real", "1.5"), ("sub.g.offset", "Real", "1.0")) + """
    <ssd:Elements>
      """ + gain("src") + """
      <ssd:System name="sub">
        <ssd:Connectors>
          <ssd:Connector name="in" kind="input"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="out" kind="output"><ssc:Real/></ssd:Connector>
          <ssd:Connector name="gain" kind="parameter"><ssc:Real/></ssd:Connector>
        </ssd:Connectors>
        """ + inline(("gain", "Real", "5")) + """
        <ssd:Elements>""" + gain("g", inline(("offset", "Real", "100"))) + """</ssd:Elements>
        <ssd:Connections>
          <ssd:Connection startConnector="in" endElement="g" endConnector="u"/>
          <ssd:Connection startConnector="gain" endElement="g" endConnector="k"/>
          <ssd:Connection startElement="g" startConnector="y" endConnector="out">
            <ssc:LinearTransformation factor="1.0" offset="-1.0"/></ssd:Connection>
        </ssd:Connections>
        <ssd:Annotations><ssc:Annotation type="org.openmodelica"><oms:Annotations/></ssc:Annotation></ssd:Annotations>
      </ssd:System>
      """ + gain("sink", '<ssd:ParameterBindings><ssd:ParameterBinding source="resources/sink.ssv"/>'
                         '</ssd:ParameterBindings>') + """
    </ssd:Elements>
    <ssd:Connections>
      <ssd:Connection startConnector="level" endElement="src" endConnector="offset"/>
      <ssd:Connection startElement="src" startConnector="y" endElement="sub" endConnector="in">
        <ssc:LinearTransformation factor="2.0" offset="0.0"/></ssd:Connection>
      <ssd:Connection startElement="sub" startConnector="out" endElement="sink" endConnector="u"/>
      <ssd:Connection startElement="sink" startConnector="y" endConnector="result"/>
    </ssd:Connections>
  </ssd:System>
""" + TAIL
SINK_SSV = ssv(("k", "Real", "2"), root=True)


def _nested_expected() -> dict[str, float]:
    src = 1.5                        # u = 0, offset = the root's 'level' through a parameter connection
    g = 5.0 * (2.0 * src) + 1.0      # k from sub's 'gain' connector, offset from the root (outer wins over 100)
    return {"src.y": src, "sub.g.y": g, "sink.y": 2.0 * (g - 1.0)}


def test_nested_systems_are_flattened(package):
    """Nested system with input, output and parameter connectors; the chain src.y -> sub.in -> g.u is one
    connection with the composed transformation, g.y -> sub.out -> sink.u one with offset -1."""
    ssp = package(NESTED, files={"resources/sink.ssv": SINK_SSV})
    sc = load_ssp(ssp)
    assert set(sc.components) == {"src", "sub.g", "sink"}
    conns = {(c["from"], c["to"], c.get("gain", 1.0), c.get("offset", 0.0)) for c in sc.connections}
    assert conns == {("src.y", "sub.g.u", 2.0, 0.0), ("sub.g.y", "sink.u", 1.0, -1.0)}
    assert sc.components["sub.g"].parameters == {"offset": 1.0, "k": 5.0}
    df = cli_run(ssp)
    for column, value in _nested_expected().items():
        assert df[column].iloc[-1] == value
    assert main(["run", str(ssp), "-o", str(ssp.with_suffix(".b.csv")), "--quiet", "--set", "sub.g.k=4"]) == 0
    assert pd.read_csv(ssp.with_suffix(".b.csv"))["sub.g.y"].iloc[-1] == 4.0 * 3.0 + 1.0


def test_round_trip_of_a_nested_package(package, tmp_path):
    """Import -> export -> import gives the same system, and the same CSV byte for byte; the export keeps the
    hierarchy (g inside system sub, reached through sub's connectors)."""
    import xml.etree.ElementTree as ET

    from cosim.formats.ssp_xml import NS

    first = load_ssp(package(NESTED, files={"resources/sink.ssv": SINK_SSV}))
    exported = export_ssp(first, tmp_path / "again.ssp")
    root = ET.fromstring(zipfile.ZipFile(exported).read("SystemStructure.ssd"))
    sub = root.find("ssd:System/ssd:Elements/ssd:System[@name='sub']", NS)
    assert [c.get("name") for c in sub.findall("ssd:Elements/ssd:Component", NS)] == ["g"]
    assert {(c.get("name"), c.get("kind")) for c in sub.findall("ssd:Connectors/ssd:Connector", NS)} == \
        {("g.u", "input"), ("g.y", "output")}
    again = load_ssp(exported)
    assert {n: s.parameters for n, s in again.components.items()} == \
        {n: s.parameters for n, s in first.components.items()}
    strip = lambda conns: sorted((c["from"], c["to"], c.get("gain", 1.0), c.get("offset", 0.0)) for c in conns)
    assert strip(again.connections) == strip(first.connections)
    a = first.execution(csv=tmp_path / "a.csv").execute()
    b = again.execution(csv=tmp_path / "b.csv").execute()
    assert a.rows == b.rows and (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()


# item 9: --record and --no-validate --------------------------------------------------------------------------
def test_record_patterns_on_the_command_line(package, capsys):
    ssp = package(NESTED, files={"resources/sink.ssv": SINK_SSV})
    df = cli_run(ssp, "--record", "sub.*.y,sink.y", "--record", "src.y")
    assert list(df.columns) == ["time", "sub.g.y", "sink.y", "src.y"]
    capsys.readouterr()
    assert main(["run", str(ssp), "-o", str(ssp.with_suffix(".c.csv")), "--quiet", "--record", "sub.g.yy"]) == 2
    assert "--record: component 'sub.g' has no variable 'yy' (did you mean 'y'?)" in capsys.readouterr().err
    assert main(["run", str(ssp), "-o", str(ssp.with_suffix(".c.csv")), "--quiet", "--record", "sub.*.z"]) == 2
    assert "--record: 'sub.*.z' matches no output" in capsys.readouterr().err


def test_no_validate_runs_an_fmu_fmpy_would_refuse(package, build_test_fmu, tmp_path, capsys):
    """An FMU without ModelStructure/InitialUnknowns (a schema deviation fmpy's validation reports): refused by
    default, run with --no-validate."""
    from patched_fmus import patch_model_description

    def drop(md: bytes) -> bytes:
        start, end = md.index(b"<InitialUnknowns>"), md.index(b"</InitialUnknowns>") + len(b"</InitialUnknowns>")
        return md[:start] + md[end:]

    fmu = patch_model_description(build_test_fmu("gain", "2.0"), tmp_path / "deviant.fmu", drop)
    ssp = package(SYSTEM_BOUND.format(bindings=inline(("Gain1.k", "Real", "13"), ("Gain1.u", "Real", "14"))),
                  fmu=fmu)
    assert main(["run", str(ssp), "-o", str(tmp_path / "r.csv"), "--quiet"]) != 0
    assert "InitialUnknowns" in capsys.readouterr().err
    np.testing.assert_array_equal(cli_run(ssp, "--no-validate")["Gain1.y"], 182.0)


# nothing ignored: malformed and unsupported, each exit 2 naming element and attribute --------------------------
def _one(bindings: str) -> str:
    return SYSTEM_BOUND.format(bindings=bindings)


CONNECTED = HEAD + """<ssd:System name="Root"><ssd:Elements>""" + gain("a") + gain("b") + """</ssd:Elements>
  <ssd:Connections><ssd:Connection startElement="a" startConnector="y" endElement="b" endConnector="u">
    <ssc:LinearTransformation factor="2.0"/></ssd:Connection></ssd:Connections></ssd:System>""" + TAIL



def _ours(element: str) -> str:
    """CONNECTED with our own experiment annotation holding `element`."""
    return CONNECTED.replace('<ssc:Annotation type="org.openmodelica">',
                             '<ssc:Annotation type="org.exo-cosim">' + element + "</ssc:Annotation>"
                             '<ssc:Annotation type="org.openmodelica">').replace(
        "xmlns:oms=", 'xmlns:cosim="https://github.com/exo-cosim/ssp-annotations" xmlns:oms=')


MALFORMED = [   # (the ssd text, what the message must name)
    (CONNECTED.replace('factor="2.0"', 'factor="two"'), r"line \d+: <ssc:LinearTransformation>: factor='two' is not a number"),
    (CONNECTED.replace(' startConnector="y"', ""), "attribute 'startConnector' is missing"),
    (CONNECTED.replace('endConnector="u">', 'endConnector="u" suppressUnitConversion="maybe">'),
     "suppressUnitConversion='maybe' is not a boolean"),
    (CONNECTED.replace('kind="input"', 'kind="inout"', 1), "kind='inout' is not one of input, output"),
    (CONNECTED.replace('kind="input"', 'kind="sideways"', 1), "kind='sideways'"),
    (CONNECTED.replace('<ssd:Connector name="u" kind="input">', '<ssd:Connector kind="input">', 1),
     "<ssd:Connector>: attribute 'name' is missing"),
    (CONNECTED.replace('startTime="0.0"', 'startTime="soon"'), "startTime='soon' is not a number"),
    (CONNECTED.replace('stopTime="1.0"', 'stopTime="inf"'), "stopTime='inf' is not a finite number"),
    (CONNECTED.replace('type="application/x-fmu-sharedlibrary"', 'implementation="Hybrid"', 1),
     "implementation='Hybrid' is not one of any, CoSimulation, ModelExchange"),
    (CONNECTED.replace(' source="resources/gain.fmu"', "", 1), "attribute 'source' is missing"),
    (CONNECTED.replace('<ssd:Connection ', '<ssd:Connection startElement="a" ', 1), "duplicate attribute"),
    (_one(inline(("Gain1.k", "Real", "1,5"))), "<ssv:Real>: value='1,5' is not a number"),
    (_one(inline(("Gain1.n_substeps", "Integer", "2.5"))), "value='2.5' is not an integer"),
    (_one(inline(("Gain1.flag", "Boolean", "yes"))), "value='yes' is not a boolean"),
    (_one(inline(("Gain1.k", "Quaternion", "1"))), "element ssv:Quaternion is not supported"),
    (_one(inline(("Gain1.k", "Real", "1")).replace('name="Gain1.k"', "")), "attribute 'name' is missing"),
    (_one(inline(("Gain2.k", "Real", "1"))), "'Gain2.k' names no connector of the system"),
    (CONNECTED.replace("<ssd:Elements>", "<ssd:SignalDictionaries/><ssd:Elements>"),
     r"line \d+: <ssd:SignalDictionaries>: element ssd:SignalDictionaries is not supported inside ssd:System"),
    (CONNECTED.replace('<ssc:LinearTransformation factor="2.0"/>',
                       '<ssc:IntegerMappingTransformation><ssc:MapEntry source="1" target="2"/>'
                       "</ssc:IntegerMappingTransformation>"),
     "element ssc:IntegerMappingTransformation is not supported inside ssd:Connection"),
    (CONNECTED.replace('<ssd:Component name="a"', '<ssd:Component name="a" color="red"', 1),
     "attribute 'color' of ssd:Component is not supported"),
    (CONNECTED.replace('endElement="b"', 'endElement="c"'), "no element 'c' in the system"),
    (CONNECTED.replace('name="k" kind="parameter"', 'name="kk" kind="parameter"', 1),
     "connector 'kk' is not a variable of gain.fmu \\(did you mean 'k'"),
    (CONNECTED.replace('name="y" kind="output"', 'name="y" kind="input"', 1),
     "connector 'y' is declared kind='input', but gain.fmu has it as causality 'output'"),
    (CONNECTED.replace('name="b"', 'name="a"'), "a second element named 'a'"),
    (CONNECTED.replace('source="resources/gain.fmu"', 'source="/etc/passwd"', 1), "absolute path"),
    (CONNECTED.replace('source="resources/gain.fmu"', 'source="file:///tmp/gain.fmu"', 1), "a URI"),
    (CONNECTED.replace('source="resources/gain.fmu"', 'source="../../../../tmp/gain.fmu"', 1),
     "leads outside the package"),
    (CONNECTED.replace('source="resources/gain.fmu"', 'source="resources/../../gain.fmu"', 1),
     "leads outside the package"),
    (CONNECTED.replace('source="resources/gain.fmu"', 'source="http://example.org/gain.fmu"', 1), "a URI"),
    (_ours('<cosim:Output every="0"/>'), "every=0 must be >= 1"),
    (_ours('<cosim:Output every="often"/>'), "every='often' is not an integer"),
    (_ours('<cosim:Experiment order="a c"/>'), "order names 'c', which is not a component"),
    (_ours("").replace("</ssd:Connectors>\n  <ssd:ElementGeometry",
                       "</ssd:Connectors><ssd:Annotations><ssc:Annotation type=\"org.exo-cosim\"><cosim:Component "
                       "options='{\"validate\": \"no\"}'/></ssc:Annotation></ssd:Annotations>\n  <ssd:ElementGeometry", 1),
     "option validate = 'no' is not bool"),
    (CONNECTED.replace('<?xml version="1.0" encoding="UTF-8"?>',
                       '<?xml version="1.0"?><!DOCTYPE x [<!ENTITY e "e">]>'), "DOCTYPE"),
]


@pytest.mark.parametrize("ssd, message", MALFORMED, ids=[f"m{i}" for i in range(len(MALFORMED))])
def test_malformed_or_unsupported_is_exit_2_naming_it(package, capsys, ssd, message):
    ssp = package(ssd)
    with pytest.raises(ConfigError, match=message):
        load_ssp(ssp)
    assert main(["validate", str(ssp)]) == 2
    err = capsys.readouterr().err
    assert "internal error" not in err and "x.ssp" in err


def test_a_symlink_out_of_an_unpacked_package_is_refused(tmp_path, build_test_fmu):
    """The check is on the resolved path: a link inside the folder to an FMU outside it is refused."""
    folder = tmp_path / "pkg"
    (folder / "resources").mkdir(parents=True)
    (folder / "resources" / "gain.fmu").symlink_to(build_test_fmu("gain", "2.0"))
    (folder / "SystemStructure.ssd").write_text(CONNECTED)
    with pytest.raises(ConfigError, match="leads outside the package"):
        load_ssp(folder)


DEEP = HEAD + """<ssd:System name="Root"><ssd:Elements>
  <ssd:System name="A"><ssd:Connectors><ssd:Connector name="o" kind="output"><ssc:Real/></ssd:Connector></ssd:Connectors>
    <ssd:Elements>
      <ssd:System name="B"><ssd:Connectors><ssd:Connector name="o" kind="output"><ssc:Real/></ssd:Connector>
        </ssd:Connectors><ssd:Elements>""" + gain("g1", inline(("offset", "Real", "2"))) + gain("g3") + """</ssd:Elements>
        <ssd:Connections><ssd:Connection startElement="g1" startConnector="y" endConnector="o"/>
          <ssd:Connection startElement="g1" startConnector="y" endElement="g3" endConnector="u"/></ssd:Connections>
      </ssd:System></ssd:Elements>
    <ssd:Connections><ssd:Connection startElement="B" startConnector="o" endConnector="o"/></ssd:Connections>
  </ssd:System>
  <ssd:System name="C"><ssd:Connectors><ssd:Connector name="i" kind="input"><ssc:Real/></ssd:Connector></ssd:Connectors>
    <ssd:Elements>""" + gain("g2", inline(("k", "Real", "3"))) + """</ssd:Elements>
    <ssd:Connections><ssd:Connection startConnector="i" endElement="g2" endConnector="u"/></ssd:Connections>
  </ssd:System>
  """ + gain("g4") + """
</ssd:Elements><ssd:Connections>
  <ssd:Connection startElement="A" startConnector="o" endElement="C" endConnector="i">
    <ssc:LinearTransformation factor="0.5" offset="0.25"/></ssd:Connection>
  <ssd:Connection startElement="A" startConnector="o" endElement="g4" endConnector="u"/>
</ssd:Connections></ssd:System>""" + TAIL


def test_two_levels_deep_and_back(package, tmp_path):
    """A.B.g1 feeds C.g2 through three system connectors (x 0.5 + 0.25), A.B.g3 inside B and g4 at the root:
    g2.y = 3 (0.5 * 2 + 0.25) = 3.75; exported and imported again, the same connections and CSV bytes."""
    first = load_ssp(package(DEEP))
    strip = lambda conns: sorted((c["from"], c["to"], c.get("gain", 1.0), c.get("offset", 0.0)) for c in conns)
    assert strip(first.connections) == [("A.B.g1.y", "A.B.g3.u", 1.0, 0.0), ("A.B.g1.y", "C.g2.u", 0.5, 0.25),
                                        ("A.B.g1.y", "g4.u", 1.0, 0.0)]
    again = load_ssp(export_ssp(first, tmp_path / "deep.ssp"))
    assert strip(again.connections) == strip(first.connections)
    a = first.execution(csv=tmp_path / "a.csv").execute()
    again.execution(csv=tmp_path / "b.csv").execute()
    assert (tmp_path / "a.csv").read_bytes() == (tmp_path / "b.csv").read_bytes()
    assert pd.read_csv(tmp_path / "a.csv")["C.g2.y"].iloc[-1] == 3.75 and a.rows == 11


def test_map_transformations_in_a_parameter_mapping(package):
    """ssc:IntegerMappingTransformation and BooleanMappingTransformation tables of ssc:MapEntry: 2 -> 4 and
    false -> true; one source feeding two targets; a value the table lacks is an error naming it."""
    mapping = ('<ssd:ParameterMapping><ssm:ParameterMapping version="1.0">'
               '<ssm:MappingEntry source="n" target="Gain1.n_substeps"><ssc:IntegerMappingTransformation>'
               '<ssc:MapEntry source="1" target="3"/><ssc:MapEntry source="2" target="4"/>'
               "</ssc:IntegerMappingTransformation></ssm:MappingEntry>"
               '<ssm:MappingEntry source="on" target="Gain1.flag"><ssc:BooleanMappingTransformation>'
               '<ssc:MapEntry source="false" target="true"/></ssc:BooleanMappingTransformation></ssm:MappingEntry>'
               '<ssm:MappingEntry source="gain" target="Gain1.k"/><ssm:MappingEntry source="gain" target="Gain1.u"/>'
               "</ssm:ParameterMapping></ssd:ParameterMapping>")
    bindings = inline(("n", "Integer", "2"), ("on", "Boolean", "false"), ("gain", "Real", "3"), mapping=mapping)
    params = load_ssp(package(SYSTEM_BOUND.format(bindings=bindings))).components["Gain1"].parameters
    assert params == {"n_substeps": 4, "flag": True, "k": 3.0, "u": 3.0}
    without_flag = bindings.replace('<ssv:Parameter name="on"><ssv:Boolean value="false"/></ssv:Parameter>', "")
    without_flag = without_flag[:without_flag.index('<ssm:MappingEntry source="on"')] + \
        without_flag[without_flag.index('<ssm:MappingEntry source="gain" target="Gain1.k"/>'):]
    np.testing.assert_array_equal(cli_run(package(SYSTEM_BOUND.format(bindings=without_flag), "ok.ssp"))["Gain1.y"],
                                  9.0)
    unmapped = bindings.replace('<ssv:Integer value="2"/>', '<ssv:Integer value="7"/>')
    with pytest.raises(ConfigError, match="no ssc:MapEntry for the value 7"):
        load_ssp(package(SYSTEM_BOUND.format(bindings=unmapped), "bad.ssp"))


def test_root_connectors_without_a_value_are_noted(package, capsys):
    """OMSimulator's packages give the root system connectors: an input nothing drives leaves Gain1.u at its
    start (y = 13 * 0), a bound parameter connector that feeds nothing has no effect; both are said."""
    ssd = HEAD + """<ssd:System name="Root"><ssd:Connectors>
        <ssd:Connector name="Input_1" kind="input"><ssc:Real/></ssd:Connector>
        <ssd:Connector name="spare" kind="parameter"><ssc:Real/></ssd:Connector></ssd:Connectors>
      """ + inline(("Gain1.k", "Real", "13"), ("spare", "Real", "-40")) + "<ssd:Elements>" + gain("Gain1") + \
        """</ssd:Elements><ssd:Connections><ssd:Connection startConnector="Input_1" endElement="Gain1" endConnector="u"/>
      </ssd:Connections></ssd:System>""" + TAIL
    df = cli_run(package(ssd))
    out = capsys.readouterr().out
    assert "Gain1.u is connected to the system connector Input_1, which nothing drives" in out
    assert "spare = -40.0 is bound to a system connector that feeds no component" in out
    np.testing.assert_array_equal(df["Gain1.y"], 0.0)
