"""The job examples of the documentation (README.md, docs/guide.md) against a
client generated from the committed spec: every JSON body they send to
`POST /v1/jobs` (curl `-d '{...}'`
bodies and inline `{"kind": ...}` examples) must be accepted by the generated
request model of its kind (the schema the spec's `kind` discriminator maps it
to). Shell variables in the bodies stand for ids and become example ids;
`{...}` (an elided object) becomes a small `directions` object.

Usage: python3 .ci/readme_jobs.py GENERATED_MODELS.py openapi/openapi.json DOC.md..."""

import importlib.util
import json
import re
import sys


def examples(readme):
    """(line, JSON text) of every job body in a document's text."""
    found = []
    for m in re.finditer(r"/v1/jobs\"? -d '(\{.*?\})'", readme, re.S):
        found.append((readme.count("\n", 0, m.start()) + 1, m.group(1)))
    for m in re.finditer(r"`(\{\"kind\": .*?\})`", readme, re.S):
        found.append((readme.count("\n", 0, m.start()) + 1, m.group(1)))
    return found


def as_json(text):
    """The body a shell would send, with ids for its variables."""
    text = text.replace("'\"$CATS\"'", '["m_a", "m_b", "m_c"]')
    text = re.sub(r"\"'\"\$(\w+)\"'\"", lambda m: json.dumps(m.group(1).lower() + "_id"), text)
    text = text.replace("{...}", '{"fibonacci": 100}')
    return json.loads(text)


def main():
    models, spec_path, docs = sys.argv[1], sys.argv[2], sys.argv[3:]
    spec = importlib.util.spec_from_file_location("generated", models)
    generated = importlib.util.module_from_spec(spec)
    # pydantic resolves generic models through sys.modules.
    sys.modules["generated"] = generated
    spec.loader.exec_module(generated)
    body_schema = json.load(open(spec_path))["paths"]["/v1/jobs"]["post"]["requestBody"][
        "content"]["application/json"]["schema"]
    mapping = body_schema["discriminator"]["mapping"]
    bodies = [(doc, line, text) for doc in docs for line, text in examples(open(doc).read())]
    kinds = set()
    for doc, line, text in bodies:
        body = as_json(text)
        name = mapping[body["kind"]].rsplit("/", 1)[-1]
        getattr(generated, name).model_validate(body)
        kinds.add(body["kind"])
        print(f"   {doc}:{line}: {body['kind']} accepted by {name}")
    assert kinds == set(mapping), f"kinds without a documented example: {set(mapping) - kinds}"
    print(f"== {len(bodies)} documented job examples ({len(kinds)} kinds) accepted by their generated request models")


if __name__ == "__main__":
    main()
