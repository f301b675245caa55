"""Bind addresses, tokens and the websocket origin rule."""

from __future__ import annotations

import pytest

from teleop.web.access import AccessPolicy, BindAddressError, is_loopback, parse_bind, same_origin


def test_the_default_bind_needs_no_token_and_an_explicit_one_gets_a_random_token():
    assert AccessPolicy.for_bind(False).token is None
    a, b = AccessPolicy.for_bind(True), AccessPolicy.for_bind(True)
    assert a.token and b.token and a.token != b.token and len(a.token) >= 32
    assert a.url("10.0.0.5", 8080) == f"http://10.0.0.5:8080/?token={a.token}"
    assert AccessPolicy(None).url("127.0.0.1", 8080) == "http://127.0.0.1:8080/"
    assert AccessPolicy(None).url("::1", 81) == "http://[::1]:81/"


def test_the_token_is_accepted_from_the_query_or_the_cookie_only():
    policy = AccessPolicy("s3cret-token")
    assert policy.allows("/?token=s3cret-token", None)
    assert policy.allows("/teleop/control", "other=1; teleop_token=s3cret-token")
    assert not policy.allows("/", None)
    assert not policy.allows("/?token=s3cret-tokeN", None)
    assert not policy.allows("/?token=", "teleop_token=wrong")
    assert not policy.allows("/", "garbage;;==")
    assert "HttpOnly" in policy.set_cookie() and "SameSite=Strict" in policy.set_cookie()
    assert AccessPolicy(None).allows("/", None) and AccessPolicy(None).set_cookie() is None


def test_websockets_must_come_from_the_page_origin():
    assert same_origin("http://127.0.0.1:8080", "127.0.0.1:8080")
    assert same_origin("http://LOCALHOST:8080", "localhost:8080")
    assert not same_origin("http://evil.example", "127.0.0.1:8080")
    assert not same_origin("http://127.0.0.1:9999", "127.0.0.1:8080")
    assert same_origin(None, "127.0.0.1:8080")  # a non-browser client (the token still applies)


def test_bind_addresses_are_checked():
    assert parse_bind("0.0.0.0") == "0.0.0.0"
    assert parse_bind("localhost") == "127.0.0.1"
    assert parse_bind("::") == "::"
    assert is_loopback("127.0.0.2") and is_loopback("::1") and not is_loopback("10.1.2.3")
    with pytest.raises(BindAddressError, match="IP address"):
        parse_bind("my laptop")
