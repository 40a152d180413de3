openapi: 3.0.3
info:
  title: vgl laboratory service
  version: 0.1.0
  description: |
    The REST API of `vgl serve`: submit triaxial tests, follow them, read their curves and
    snapshots. Bodies are JSON unless stated. Every error body has the form
    `{"error": message, "errors": [{"path", "message"}]}`; `path` names the request field
    (dotted, e.g. `specimen.porosity`), the query parameter or the path parameter at fault,
    or is empty. With `--token-file`, requests that change state (POST, DELETE) need
    `Authorization: Bearer <token>` (401 otherwise); reads stay open. Requests are limited
    to 1 MiB of body (413) and 16 KiB of header (431).
servers:
  - url: http://127.0.0.1:8080
components:
  securitySchemes:
    bearer: {type: http, scheme: bearer}
  parameters:
    id:
      name: id
      in: path
      required: true
      description: test id, a positive integer (400 otherwise, 404 if there is no such test)
      schema: {type: integer, minimum: 1}
  schemas:
    Error:
      type: object
      required: [error, errors]
      properties:
        error: {type: string}
        errors:
          type: array
          items:
            type: object
            required: [path, message]
            properties:
              path: {type: string}
              message: {type: string}
        reason:
          type: string
          enum: [content_type, parse]
          description: on 415, whether the Content-Type or the JSON parse was at fault
    TestRequest:
      description: The test request of docs/request.md (vgl::lab::parse_request). A list of
        confining pressures in test.confining_pressure_pa makes a series of tests. Its JSON
        Schema (every field with its range, SI unit, the unit people write, default and order)
        is served by GET /api/schema, generated from the parser's own field table.
      type: object
      externalDocs: {description: 'the JSON Schema of TestRequest, from the parser', url: /api/schema}
    Status:
      type: string
      enum: [queued, running, done, failed, cancelled]
    Test:
      type: object
      properties:
        id: {type: integer}
        name: {type: string}
        status: {$ref: '#/components/schemas/Status'}
        priority: {type: integer}
        series_id: {type: integer, nullable: true}
        progress: {type: number, minimum: 0, maximum: 1, description: fraction of the whole test}
        phase: {type: string, description: 'preparation, consolidation, b_check, shearing'}
        eta_s: {type: number, description: estimated seconds left}
        estimate:
          type: object
          properties:
            seconds: {type: number}
            particle_steps: {type: number}
        error: {type: string, description: only when failed}
        request: {type: object, description: 'the resolved request (every default filled in), in GET /api/tests/{id} only'}
        summary: {type: object, nullable: true, description: 'peak q, friction angles, ... (when done)'}
        cost: {type: object, nullable: true, description: 'wall time per phase, steps, particle_steps_per_s'}
        notes: {nullable: true, description: reductions applied and warnings}
        created_at: {type: number, description: unix seconds}
        started_at: {type: number, nullable: true}
        finished_at: {type: number, nullable: true}
        links:
          type: object
          properties:
            self: {type: string}
            curve: {type: string}
            snapshots: {type: string}
    Event:
      type: object
      properties:
        id: {type: integer, description: test id}
        status: {$ref: '#/components/schemas/Status'}
        progress: {type: number}
        phase: {type: string}
        eta_s: {type: number}
        error: {type: string}
  responses:
    BadRequest:
      description: invalid parameter
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    NotFound:
      description: no such test (or file)
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    Unauthorized:
      description: a token is configured and the request lacks it
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
paths:
  /api/health:
    get:
      summary: liveness
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: {type: string, enum: [ok]}
                  version: {type: string}
  /api/openapi.yaml:
    get:
      summary: this document
      responses:
        '200': {description: the OpenAPI document, content: {application/yaml: {}}}
  /api/tests:
    post:
      summary: submit a test (or a series)
      security: [{bearer: []}, {}]
      parameters:
        - name: priority
          in: query
          description: higher runs first; FIFO within a priority (it is not part of the request body)
          schema: {type: integer, minimum: -1000, maximum: 1000, default: 0}
        - name: dry_run
          in: query
          description: 'true: validate and estimate only; answers 200 with the parsed tests and
            their estimates ({"dry_run", "series", "tests": [{"name", "request", "estimate"}],
            "notes", "estimate"}) and queues nothing; errors answer as without it'
          schema: {type: boolean, default: false}
      requestBody:
        required: true
        content:
          application/json:
            schema: {$ref: '#/components/schemas/TestRequest'}
      responses:
        '201':
          description: queued
          headers:
            Location: {schema: {type: string}}
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: integer, description: the first (or only) test}
                  ids: {type: array, items: {type: integer}}
                  series_id: {type: integer, nullable: true}
                  estimate:
                    type: object
                    description: the up-front run time (all tests of a series, one after the other), on
                      one engine thread, times the calibration
                    properties:
                      seconds: {type: number}
                      calibration: {type: number, description: 'median of measured / estimated wall time
                          over the last 20 finished tests on this server (1 below 3 of them)'}
                      calibration_samples: {type: integer}
        '400':
          description: every validation error of the request (or a bad ?priority)
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '413':
          description: body over 1 MiB
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '415':
          description: the body is not JSON; reason says whether the Content-Type (not
            application/json) or the parse failed
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '422':
          description: refused up front, too many grains or too long an estimated run
            (particles x steps); the message gives the reason and the limit
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    get:
      summary: list tests, oldest first
      parameters:
        - {name: status, in: query, schema: {$ref: '#/components/schemas/Status'}}
        - {name: series, in: query, schema: {type: integer, minimum: 1}}
        - {name: limit, in: query, schema: {type: integer, minimum: 1, maximum: 1000, default: 50}}
        - {name: offset, in: query, schema: {type: integer, minimum: 0, default: 0}}
      responses:
        '200':
          description: one page
          content:
            application/json:
              schema:
                type: object
                properties:
                  tests: {type: array, items: {$ref: '#/components/schemas/Test'}}
                  total: {type: integer, description: matching tests over all pages}
                  limit: {type: integer}
                  offset: {type: integer}
        '400': {$ref: '#/components/responses/BadRequest'}
  /api/tests/{id}:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      summary: a test, with its request, status, progress, summary, cost and error
      responses:
        '200': {description: the test, content: {application/json: {schema: {$ref: '#/components/schemas/Test'}}}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/NotFound'}
    delete:
      summary: cancel a queued or running test, or delete a finished one
      security: [{bearer: []}, {}]
      responses:
        '200': {description: 'cancelled (was queued: {"status":"cancelled"}) or deleted ({"deleted":true})'}
        '202': {description: 'running: the worker stops within a second ({"status":"cancelling"})'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '404': {$ref: '#/components/responses/NotFound'}
        '409': {description: the test is changing state this instant; try again}
  /api/tests/{id}/curve:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      summary: the recorded curve so far (columns of vgl::lab::kRecordColumns)
      parameters:
        - {name: format, in: query, schema: {type: string, enum: [json, csv], default: json}}
        - name: since
          in: query
          description: only the rows from this one on (rows count from 0); a client following a
            running test asks again with the answer's `next`
          schema: {type: integer, minimum: 0, default: 0}
      responses:
        '200':
          description: 'JSON columns, or CSV whose header is exactly the column names'
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: integer}
                  columns: {type: array, items: {type: string}}
                  data: {type: object, additionalProperties: {type: array, items: {type: number, nullable: true}}}
                  rows: {type: integer, description: rows in this answer}
                  since: {type: integer}
                  next: {type: integer, description: 'since + rows: the ?since= of the next call'}
            text/csv: {}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/NotFound'}
  /api/tests/{id}/snapshots:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      summary: the snapshots of the grains taken so far, and the fields and views their pictures offer
      responses:
        '200':
          description: list
          content:
            application/json:
              schema:
                type: object
                properties:
                  id: {type: integer}
                  fields:
                    type: array
                    description: 'what a picture can colour by: pore_pressure, displacement, rotation, speed, layers, broken_bonds, force_chains'
                    items:
                      type: object
                      properties: {name: {type: string}, label: {type: string}, units: {type: string}}
                  views:
                    type: array
                    description: 'cameras: perspective (3/4, near half cut away), section (vertical slab through the axis), top (from above onto a cut at mid-height)'
                    items:
                      type: object
                      properties: {name: {type: string}, label: {type: string}}
                  snapshots:
                    type: array
                    items:
                      type: object
                      properties:
                        index: {type: integer}
                        axial_strain: {type: number}
                        stage: {type: string, description: 'when it was taken: shearing'}
                        fields: {type: array, items: {type: string}, description: 'point data in the legacy VTK file: radius, speed, pore_pressure'}
                        url: {type: string, description: 'legacy ASCII VTK ({n}.vtk)'}
                        png: {type: string, nullable: true, description: 'the picture ({n}.png); null for snapshots stored before schema 3'}
                        vtk: {type: string, nullable: true, description: 'VTK XML ({n}.vtu); null for snapshots stored before schema 3'}
        '404': {$ref: '#/components/responses/NotFound'}
  /api/tests/{id}/snapshots/{file}:
    parameters:
      - {$ref: '#/components/parameters/id'}
      - {name: file, in: path, required: true, description: '{n}.png, {n}.vtu or {n}.vtk', schema: {type: string}}
    get:
      summary: a snapshot as a picture (PNG, drawn off-screen once and cached), VTK XML or legacy ASCII VTK
      description: |
        All three are made from the snapshot's stored binary state. `.png` takes `field`
        (default displacement), `view` (default perspective), `width` (default 800) and
        `height` (default 600), each 64 to 2048; `.vtu` takes `part` (grains, contacts or walls;
        default grains): appended-binary UnstructuredGrids that ParaView opens.
      parameters:
        - {name: field, in: query, schema: {type: string, enum: [pore_pressure, displacement, rotation, speed, layers, broken_bonds, force_chains]}}
        - {name: view, in: query, schema: {type: string, enum: [perspective, section, top]}}
        - {name: width, in: query, schema: {type: integer, minimum: 64, maximum: 2048}}
        - {name: height, in: query, schema: {type: integer, minimum: 64, maximum: 2048}}
        - {name: part, in: query, schema: {type: string, enum: [grains, contacts, walls]}}
      responses:
        '200':
          description: the picture or the VTK file (header X-Vgl-Cache says whether a picture came from the cache)
          content:
            image/png: {}
            application/octet-stream: {}
        '400': {$ref: '#/components/responses/BadRequest'}
        '404': {$ref: '#/components/responses/NotFound'}
        '500': {description: the renderer has no OpenGL context or font (the message says which)}
  /api/events:
    get:
      summary: Server-Sent Events of progress and state changes
      description: |
        `event: status` on every state change, `event: progress` while a test runs (at most
        about five a second per test); `data` is one line of JSON (schema Event). A comment
        line arrives every 15 s. `?test=ID` limits the stream to one test. Status frames carry
        an `id:` (the stored event's row); a client reconnecting with `Last-Event-ID` (browsers
        send it by themselves) first gets the status events stored after it and the current
        progress of the running tests, so it loses no state. Progress frames carry no id.
      parameters:
        - {name: test, in: query, schema: {type: integer}}
        - {name: Last-Event-ID, in: header, schema: {type: integer, minimum: 0}}
      responses:
        '200':
          description: the event stream
          content:
            text/event-stream:
              schema: {$ref: '#/components/schemas/Event'}
  /api/schema:
    get:
      summary: the JSON Schema (2020-12) of TestRequest, from the request parser's field table
      description: |
        Every field with its bounds (minimum / exclusiveMinimum ...), `default` (absent where it
        follows from other fields; `x-default-from` says from what), `x-unit` (SI, as in the
        key's name), `x-shown` ({unit, scale}: the unit people write, value x scale) and, per
        object, `x-order` (the fields in lab-sheet order). The UI builds its form from it.
      responses:
        '200':
          description: the schema
          content:
            application/schema+json:
              schema: {type: object}
  /api/presets:
    get:
      summary: the ready test requests
      responses:
        '200':
          description: list
          content:
            application/json:
              schema:
                type: object
                properties:
                  presets:
                    type: array
                    items:
                      type: object
                      properties:
                        name: {type: string}
                        description: {type: string}
                        url: {type: string}
  /api/presets/{name}:
    get:
      summary: one preset's request
      parameters:
        - {name: name, in: path, required: true, schema: {type: string}}
      responses:
        '200': {description: 'the preset: name, description, request'}
        '404': {$ref: '#/components/responses/NotFound'}
  /api/metrics:
    get:
      summary: queue and worker figures
      responses:
        '200':
          description: figures
          content:
            application/json:
              schema:
                type: object
                properties:
                  queue_length: {type: integer}
                  busy_workers: {type: integer}
                  workers: {type: integer}
                  tests_done: {type: integer}
                  tests_failed: {type: integer}
                  particle_steps_per_s: {type: number, description: mean over the last ten finished tests}
                  event_streams: {type: integer}
                  uptime_s: {type: number}
