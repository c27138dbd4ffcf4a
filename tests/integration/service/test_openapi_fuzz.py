"""schemathesis over the generated OpenAPI: no 5xx, and every response matches the schema
(status codes, content types, bodies): up to 60 generated cases per operation, ~350 in all."""

from __future__ import annotations

import schemathesis
from hypothesis import HealthCheck, given, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance

from tests.integration.service.conftest import Api

EXAMPLES = 60


def test_no_server_errors_and_schema_conformance(api: Api, capsys) -> None:
    schema = schemathesis.openapi.from_asgi("/openapi.json", api.client.app)
    # /readyz is 503 by design until a worker heartbeats (test_api covers it): not fuzzed.
    ops = [op for op in (r.ok() for r in schema.get_all_operations()) if op.path != "/readyz"]
    assert len(ops) >= 9
    total = 0
    for op in ops:
        headers = api.h("vessel" if op.path.endswith("/replan") else "operator")

        @given(case=op.as_strategy())
        @settings(
            max_examples=EXAMPLES,
            deadline=None,
            database=None,
            suppress_health_check=list(HealthCheck),
        )
        def run(case) -> None:
            nonlocal total
            total += 1
            # Schema-valid is not always mission-valid (goal inside an obstacle, start outside
            # the workspace): those get a 422 on purpose, so "positive data accepted" is off.
            case.call_and_validate(
                headers=headers,  # noqa: B023 (run() is called at once)
                excluded_checks=[positive_data_acceptance],
            )

        run()
    with capsys.disabled():  # shown in CI's log whatever pytest's capture
        print(f"\nschemathesis: {total} cases over {len(ops)} operations")
    assert total >= 200, total
