"""detector_spec derives the message layout from the dimension, as the C++ client's
SwarmDetectorSpec does (client/trust_client.cc): the server refuses a 3D schema of 4 values."""
import pytest

from tif_trust import detector_spec


def layout(spec):
    s = spec.schema
    return (s.message_size, s.spatial_dims, s.position_offset if s.HasField("position_offset")
            else None, s.velocity_offset if s.HasField("velocity_offset") else None)


def test_2d_is_position_then_velocity_of_two_values():
    assert layout(detector_spec()) == (4, 2, 0, 2)


def test_3d_is_position_then_velocity_of_three_values():
    assert layout(detector_spec(spatial_dims=3)) == (6, 3, 0, 3)
    assert layout(detector_spec(spatial_dims=3, dt=0.05)) == (6, 3, 0, 3)
    assert detector_spec(spatial_dims=3, dt=0.05).schema.dt == 0.05


def test_an_explicit_layout_is_kept():
    assert layout(detector_spec(8, 0, 4, spatial_dims=3)) == (8, 3, 0, 4)
    assert layout(detector_spec(message_size=3, velocity_offset=None, spatial_dims=3)) == \
        (3, 3, 0, None)
    assert layout(detector_spec(position_offset=None, spatial_dims=3)) == (6, 3, None, 3)


def test_other_fields_pass_through():
    spec = detector_spec(spatial_dims=3, kind="lof", false_alarm_budget=0.02)
    assert spec.kind == "lof"
    assert spec.false_alarm_budget == 0.02


@pytest.mark.parametrize("dims", [0, 1, 4])
def test_a_dimension_other_than_2_or_3_is_refused(dims):
    with pytest.raises(ValueError, match="spatial_dims"):
        detector_spec(spatial_dims=dims)
