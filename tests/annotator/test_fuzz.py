"""Schemathesis fuzzes every operation of the OpenAPI spec, with valid and invalid inputs: no 500, ever; every
status the server answers is one the schema documents for that operation, with a body of the documented shape;
a request valid by the schema is never refused for breaking the schema (only for a rule the operation's 422
description states, type ``value_error``); a request the schema calls invalid is refused.

The cases are derandomized (the same for the same code), so CI is reproducible; raise max_examples locally to dig deeper.
"""

from __future__ import annotations

from collections import Counter

import pytest
import schemathesis
from hypothesis import HealthCheck, given, settings
from hypothesis.errors import Unsatisfiable
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance, negative_data_rejection, response_schema_conformance, status_code_conformance,
)

from annotator.app import LOOPBACK_HOSTS, AnnotatorConfig, create_app

CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]


@pytest.fixture(scope="module")
def api_schema(recording_path, results_path, tmp_path_factory):
    db = tmp_path_factory.mktemp("fuzz") / "fuzz.sqlite"
    # Schemathesis calls the app as http://testserver; the Host guard is tested in test_api.py.
    config = AnnotatorConfig(recording=recording_path, db=db, results=results_path, allowed_hosts=(*LOOPBACK_HOSTS, "testserver"))
    return schemathesis.openapi.from_asgi("/openapi.json", create_app(config))


@pytest.mark.parametrize("mode", list(schemathesis.GenerationMode), ids=lambda m: m.value)
def test_every_answer_is_documented(api_schema, mode):
    operations = [result.ok() for result in api_schema.get_all_operations()]
    assert len(operations) == 15  # every route of the API but the UI files
    positive = mode == schemathesis.GenerationMode.POSITIVE
    checks = CHECKS if positive else [*CHECKS, negative_data_rejection]
    statuses: Counter = Counter()
    fuzzed = 0
    for operation in operations:
        @given(case=operation.as_strategy(generation_mode=mode))
        @settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck), database=None, derandomize=True)
        def call(case):
            response = case.call()
            statuses[response.status_code] += 1
            case.validate_response(response, checks=checks)
            if positive and response.status_code == 422:
                kinds = {problem["type"] for problem in response.json()["detail"]}
                assert kinds == {"value_error"}, f"{case.method} {case.formatted_path} {case.body!r}: schema-valid input refused: {response.text[:300]}"

        try:
            call()
            fuzzed += 1
        except Unsatisfiable:  # an operation without inputs has no invalid ones
            assert not positive and not operation.path_parameters and not operation.body
    assert fuzzed >= 12
    ok = sum(n for status, n in statuses.items() if status < 300)
    assert ok > 0 if positive else statuses[422] > 0, statuses
