"""The package's defaults are the service's: the values it fills in itself (the schema's dimension
and time step) and the ones its documentation states equal models/detector_defaults.h, the one
table the library and the proto conversion read. Everything else the package leaves unset, so
the service's table decides."""
import inspect
import pathlib
import re

from tif_trust import detector_spec

TABLE = pathlib.Path(__file__).resolve().parents[3] / "models" / "detector_defaults.h"


def table():
    """name -> value of every `inline constexpr <type> kName = value;` in the table."""
    values = {}
    pattern = re.compile(r'inline constexpr (?:int|double|char) (k\w+)(?:\[\])? = ("[^"]*"|[-\d.e]+);')
    for match in pattern.finditer(TABLE.read_text()):
        raw = match.group(2)
        values[match.group(1)] = raw.strip('"') if raw.startswith('"') else float(raw)
    return values


def test_the_table_is_read():
    assert {"kDt", "kSpatialDims", "kFalseAlarmBudget", "kServiceDetectorKind"} <= table().keys()


def test_the_schema_defaults_are_the_tables():
    defaults = {name: p.default for name, p in inspect.signature(detector_spec).parameters.items()}
    assert defaults["dt"] == table()["kDt"]
    assert defaults["spatial_dims"] == table()["kSpatialDims"]
    spec = detector_spec()
    assert spec.schema.dt == table()["kDt"]
    assert spec.schema.spatial_dims == table()["kSpatialDims"]


def test_what_the_documentation_promises_is_the_tables():
    doc = detector_spec.__doc__
    assert f"the {table()['kServiceDetectorKind']} detector" in doc
    assert f"a {table()['kFalseAlarmBudget'] * 100:g}% false-alarm budget" in doc


def test_the_detector_fields_are_left_to_the_service():
    spec = detector_spec()
    for field in ("kind", "false_alarm_budget", "resync_after", "recovery", "history_window",
                  "calibration_fraction", "contamination", "max_condition_scale",
                  "placement_share"):
        descriptor = spec.DESCRIPTOR.fields_by_name[field]
        if descriptor.has_presence:
            assert not spec.HasField(field), field
        else:
            assert getattr(spec, field) == descriptor.default_value, field
