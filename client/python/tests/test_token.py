"""The bearer token's rule, the same as the C++ clients' (tests/server/tls_test.cc, TokenTest):
an explicit token or token file (not both) wins over $TIF_TOKEN."""
import pytest

from tif_trust import TrustClient, resolve_token


@pytest.fixture
def token_file(tmp_path):
    path = tmp_path / "token"
    path.write_text("  from-the-file-0001  \nsecond line\n")
    return str(path)


def test_without_the_environment(monkeypatch, token_file):
    monkeypatch.delenv("TIF_TOKEN", raising=False)
    assert resolve_token() == ""
    assert resolve_token(token="from-the-argument") == "from-the-argument"
    assert resolve_token(token_file=token_file) == "from-the-file-0001"


def test_an_explicit_token_or_file_wins_over_the_environment(monkeypatch, token_file):
    monkeypatch.setenv("TIF_TOKEN", "from-the-environment")
    assert resolve_token(token="from-the-argument") == "from-the-argument"
    assert resolve_token(token_file=token_file) == "from-the-file-0001"
    assert resolve_token() == "from-the-environment"
    assert resolve_token(token="") == "from-the-environment"  # empty: not given, as in C++


def test_both_explicit_sources_are_refused(token_file):
    with pytest.raises(ValueError, match="not both"):
        resolve_token(token="from-the-argument", token_file=token_file)


def test_an_empty_or_missing_file_is_an_error(tmp_path):
    empty = tmp_path / "empty"
    empty.write_text("\n")
    with pytest.raises(ValueError, match="empty"):
        resolve_token(token_file=str(empty))
    with pytest.raises(FileNotFoundError):
        resolve_token(token_file=str(tmp_path / "missing"))


def test_the_client_sends_the_resolved_token(monkeypatch):
    monkeypatch.setenv("TIF_TOKEN", "from-the-environment")
    with TrustClient("127.0.0.1:1", token="from-the-argument") as client:
        assert ("authorization", "Bearer from-the-argument") in client._metadata("s")
    monkeypatch.delenv("TIF_TOKEN")
    with TrustClient("127.0.0.1:1") as client:
        assert [k for k, _ in client._metadata("s")] == ["x-tif-swarm"]
