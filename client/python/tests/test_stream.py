"""SwarmStream's requests and decoding with missing senders and absent receivers, against the
in-process FakeService (no server)."""
import numpy as np
import pytest

from fake_service import FakeService, fake_client
from tif_trust import TrustError, pb, receiver_frame, receivers_present


def swarm_step(n=3, size=4, t=0):
    """inbox[i, j] = [10 j + t, ...]: who sent what is readable from the values."""
    inbox = np.zeros((n, n, size))
    for j in range(n):
        inbox[:, j] = 10.0 * j + t + np.arange(size) * 0.1
    return inbox


def test_a_missing_message_is_left_out_and_senders_keep_their_indices():
    inbox = swarm_step()
    inbox[0, 1] = np.nan
    frame = receiver_frame(5, inbox, 0)
    assert [m.sender for m in frame.messages] == [2]
    assert list(frame.messages[0].values) == list(inbox[0, 2])
    assert list(frame.own) == list(inbox[0, 0])


def test_a_nan_own_row_is_sent_as_no_own_state():
    inbox = swarm_step()
    inbox[1, 1] = np.nan
    assert len(receiver_frame(0, inbox, 1).own) == 0


def test_an_agent_with_nothing_to_send_sends_no_frame():
    service = FakeService()
    with fake_client(service) as client, client.stream("s") as stream:
        stream.step(swarm_step(t=0))
        inbox = swarm_step(t=1)
        inbox[1] = np.nan       # drone_1 left: it receives nothing ...
        inbox[:, 1] = np.nan    # ... and sends nothing
        assert list(receivers_present(inbox)) == [True, False, True]
        result = stream.step(inbox)
    assert service.frames(1) == {"drone_0": [2], "drone_2": [0]}
    assert list(result.sent) == [True, False, True]
    # drone_1 was heard at step 0: the service predicts it (its last message).
    assert result.missing[0, 1] and result.missing[2, 1]
    np.testing.assert_array_equal(result.values[0, 1], swarm_step(t=0)[0, 1])
    np.testing.assert_array_equal(result.values[2, 0], inbox[2, 0])
    assert np.isnan(result.values[1]).all()
    assert not result.trusted[1].any()
    assert result.trusted[0, 2] and result.trusted[2, 0]


def test_answers_are_read_by_agent_name():
    service = FakeService(untrusted={("drone_2", 0)})
    with fake_client(service) as client, client.stream("s") as stream:
        inbox = swarm_step()
        inbox[1] = np.nan
        result = stream.step(inbox)
    assert not result.trusted[2, 0] and result.recovered[2, 0]
    assert result.trusted[0, 2]
    np.testing.assert_array_equal(result.values[2, 0], inbox[2, 0] + 100.0)


def test_an_answer_for_another_agent_is_an_error():
    class Swapped(FakeService):
        def StreamFilter(self, requests, metadata, timeout):
            for response in super().StreamFilter(requests, metadata, timeout):
                response.results[0].agent = "somebody"
                yield response

    with fake_client(Swapped()) as client, client.stream("s") as stream:
        with pytest.raises(TrustError, match="somebody"):
            stream.step(swarm_step())


def test_a_step_with_nobody_present_is_not_sent():
    service = FakeService()
    with fake_client(service) as client, client.stream("s") as stream:
        result = stream.step(np.full((3, 3, 4), np.nan))
    assert service.requests == []
    assert not result.sent.any()


def test_the_first_step_resets_the_episode():
    service = FakeService()
    with fake_client(service) as client, client.stream("s") as stream:
        stream.step(swarm_step())
        stream.step(swarm_step(t=1))
        stream.reset()
        stream.step(swarm_step(t=2))
    assert [r.reset for r in service.requests] == [True, False, True]
    assert isinstance(service.requests[0], pb.StreamFilterRequest)
