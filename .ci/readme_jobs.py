"""The job examples of README.md against a client generated from the committed
spec: every JSON body the README sends to `POST /v1/jobs` (curl `-d '{...}'`
bodies and inline `{"kind": ...}` examples) must be accepted by the generated
request model of its kind (the schema the spec's `kind` discriminator maps it
to). Shell variables in the bodies stand for ids and become example ids;
`{...}` (an elided object) becomes a small `directions` object.

Usage: python3 .ci/readme_jobs.py README.md GENERATED_MODELS.py openapi/openapi.json"""

import importlib.util
import json
import re
import sys


def examples(readme):
    """(line, JSON text) of every job body in the README."""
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
    readme = open(sys.argv[1]).read()
    spec = importlib.util.spec_from_file_location("generated", sys.argv[2])
    generated = importlib.util.module_from_spec(spec)
    # pydantic resolves generic models through sys.modules.
    sys.modules["generated"] = generated
    spec.loader.exec_module(generated)
    body_schema = json.load(open(sys.argv[3]))["paths"]["/v1/jobs"]["post"]["requestBody"][
        "content"]["application/json"]["schema"]
    mapping = body_schema["discriminator"]["mapping"]
    bodies = examples(readme)
    kinds = set()
    for line, text in bodies:
        body = as_json(text)
        name = mapping[body["kind"]].rsplit("/", 1)[-1]
        getattr(generated, name).model_validate(body)
        kinds.add(body["kind"])
        print(f"   README.md:{line}: {body['kind']} accepted by {name}")
    assert len(bodies) >= 7, f"expected at least 7 job examples in the README, found {len(bodies)}"
    print(f"== {len(bodies)} README job examples ({len(kinds)} kinds) accepted by their generated request models")


if __name__ == "__main__":
    main()
