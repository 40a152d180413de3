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
    `Authorization: Bearer <token>` (401 otherwise); reads stay open. Listening beyond
    loopback needs a token (or `--insecure`, which logs a warning on every start).

    Answers any route may give:
    - 400: an HTTP/1.1 request without a Host header, a malformed request line, header,
      percent-escape or query string; the connection is closed after it.
    - 403: the Host header names neither an IP address, `localhost` nor the host of
      `--public-url` (DNS rebinding); or a POST/DELETE carries an Origin that is neither this
      server's own nor one `--cors-origin` allows (a cross-site page); or a CORS preflight
      (OPTIONS with Access-Control-Request-Method) comes from an origin `--cors-origin` does
      not allow. CORS headers go only to those origins: their preflight answers 204
      (GET, HEAD, POST, DELETE; Authorization, Content-Type, Last-Event-ID; no token needed),
      and the answers of every route to them, the event stream included, carry
      Access-Control-Allow-Origin (not those of the connection layer: 400 for a malformed
      request, 413, 431, 503 while shutting down). With --cors-origin every answer has
      Vary: Origin.
    - 413: a body over 1 MiB; 431: a header over 16 KiB (the connection is closed after).
    - 500: a fault in the server; the body names a reference to the server log, never the
      cause.
    - 503: the server is shutting down (Retry-After), or the store cannot write (see POST).

    HEAD is answered on every GET route (the headers without the body). `Expect:
    100-continue` is answered before the body is read. Absolute-form request targets
    (`http://host/api/...`) are accepted. Every request and every change of a test's state is
    logged as one JSON line on stderr (`--log-level`).
servers:
  - url: http://127.0.0.1:8080
security: [{}]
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
          enum: [content_type, parse, depth, number, storage, queue_full]
          description: 'on 415, whether the Content-Type or the JSON parse was at fault; on 400,
            a JSON limit (nested deeper than 64 levels, a number beyond a double); on 503, the
            store cannot write or the queue is full'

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
        summary: {type: object, nullable: true, description: 'peak q, friction angles, ...; fluid (drainage time factor, cavitation); a load step''s consolidation (t50_s, t90_s, final_settlement_m) (when done)'}
        cost: {type: object, nullable: true, description: 'wall time per phase and per stage of each phase (stages_s, docs/request.md), steps, particle_steps_per_s'}
        notes: {type: array, nullable: true, items: {type: string}, description: reductions applied and warnings}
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
    Forbidden:
      description: the Host does not name this server, or the Origin of a state change is not its own
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    Unavailable:
      description: the store cannot write now (reason storage, e.g. a full disk) or the server is
        shutting down; Retry-After says when to ask again
      headers:
        Retry-After: {schema: {type: integer}, description: seconds}
      content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
paths:
  /api/health:
    get:
      operationId: getHealth
      summary: liveness (answered on the I/O thread, so it stays fast under load)
      responses:
        '200':
          description: ok
          content:
            application/json:
              schema:
                type: object
                properties:
                  status: {type: string, enum: [ok, degraded], description: degraded while the store cannot write}
                  version: {type: string}
                  store: {type: string, description: '"writable", or why it cannot write'}
        '403': {$ref: '#/components/responses/Forbidden'}
  /api/openapi.yaml:
    get:
      operationId: getOpenApi
      summary: this document
      responses:
        '200': {description: the OpenAPI document, content: {application/yaml: {}}}
        '403': {$ref: '#/components/responses/Forbidden'}
  /api/tests:
    post:
      operationId: submitTests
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
            "notes", "estimate"}) and queues nothing; errors answer as without it. Each estimate
            has upper_bound: true for a cyclic test, which stops at liquefaction: the estimate is
            then all its cycles, the longest it may run, and machine_factor: the speed probe of this
            server''s CPU over the estimate''s cost tables, on the threads the test''s steps run
            on (one below 4,000 grains), and cache_holds: what the workers'' specimen cache
            holds for the test, which the estimate leaves out (specimen, friction, densest_end,
            loosest_end, range or nothing; docs/request.md, cost.estimate; the request''s limits
            apply to the estimate with the whole preparation), and waiting_s: the part of its
            seconds spent waiting for an earlier test of the same submission that prepares what it
            finds (its specimen, or its grains'' range), where the workers run the two side by side,
            and seconds_range: [least, most], the span the test may take (a state search''s
            trials, a range end''s creep, a cyclic test''s stop, the cost model''s error;
            docs/request.md), its wait''s within it (waiting_s_range).
            The total (the tests one after the other, so without the waits) has the first test''s machine_factor'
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
                      calibration: {type: number, description: 'median of measured wall time over each
                          run''s own uncalibrated estimate of the work it did (a cyclic test stopped at
                          liquefaction: the cycles it ran), over the last 20 finished tests on this
                          server (1 below 3 of them)'}
                      calibration_samples: {type: integer}
        '400':
          description: every validation error of the request (or a bad ?priority); or a JSON limit
            (reason depth, nested deeper than 64 levels; reason number, a number beyond a double
            such as 1e999), with the path of the value at fault
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '413':
          description: body over 1 MiB, or a series of more tests than --max-series (path
            test.confining_pressure_pa, refused before it is expanded)
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '415':
          description: the body is not JSON; reason says whether the Content-Type (not
            application/json) or the parse failed
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '422':
          description: refused up front, the message gives the reason and the limit - too many
            grains (--max-particles), too long an estimated run of one test (--max-run-seconds) or
            of the request's tests together (--max-request-seconds)
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
        '503':
          description: nothing queued - the store cannot write (reason storage, e.g. the disk is
            full; the server retries by itself and accepts tests again once it can write), or the
            queue holds --max-queued tests (reason queue_full); Retry-After says when to ask again
          headers:
            Retry-After: {schema: {type: integer}, description: seconds}
          content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}
    get:
      operationId: listTests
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
        '403': {$ref: '#/components/responses/Forbidden'}
  /api/tests/{id}:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      operationId: getTest
      summary: a test, with its request, status, progress, summary, cost and error
      responses:
        '200': {description: the test, content: {application/json: {schema: {$ref: '#/components/schemas/Test'}}}}
        '400': {$ref: '#/components/responses/BadRequest'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
    delete:
      operationId: cancelOrDeleteTest
      summary: cancel a queued or running test, or delete a finished one
      security: [{bearer: []}, {}]
      responses:
        '200': {description: 'cancelled (was queued, or held by no worker: {"status":"cancelled"}), finished
            this instant ({"status": its final status}) or deleted ({"deleted":true})'}
        '202': {description: 'running: the worker stops within a second ({"status":"cancelling"})'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
        '503': {$ref: '#/components/responses/Unavailable'}
  /api/tests/{id}/curve:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      operationId: getCurve
      summary: 'the recorded curve so far (columns of vgl::lab::kRecordColumns; a load step''s consolidation reads settlement_m, pore_pressure_base_pa and degree_of_consolidation against time_s)'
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
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
  /api/tests/{id}/snapshots:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      operationId: listSnapshots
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
        '400': {$ref: '#/components/responses/BadRequest'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
  /api/tests/{id}/snapshots/{file}:
    parameters:
      - {$ref: '#/components/parameters/id'}
      - {name: file, in: path, required: true, description: '{n}.png, {n}.vtu or {n}.vtk', schema: {type: string}}
    get:
      operationId: getSnapshot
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
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
        '500': {description: the renderer has no OpenGL context or font (the message says which)}
  /api/events:
    get:
      operationId: streamEvents
      summary: Server-Sent Events of progress and state changes
      description: |
        `event: status` on every state change, `event: progress` while a test runs (at most
        about five a second per test); `data` is one line of JSON (schema Event). A comment
        line arrives every 15 s. `?test=ID` limits the stream to one test (a query parameter
        like any other: percent-decoded, in any position). Status frames carry an `id:` (the
        stored event's row); a client reconnecting with `Last-Event-ID` (browsers send it by
        themselves) first gets the status events stored after it and the current progress of the
        running tests, so it loses no state. Progress frames carry no id.
      parameters:
        - {name: test, in: query, schema: {type: integer, minimum: 1}}
        - {name: Last-Event-ID, in: header, schema: {type: integer, minimum: 0}}
      responses:
        '200':
          description: the event stream
          content:
            text/event-stream:
              schema: {$ref: '#/components/schemas/Event'}
        '400': {description: test is not a positive test id, content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}}
        '403': {$ref: '#/components/responses/Forbidden'}
  /api/schema:
    get:
      operationId: getRequestSchema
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
        '403': {$ref: '#/components/responses/Forbidden'}
  /api/sweeps:
    post:
      operationId: submitSweep
      summary: 'queue the product of values over a request as one group ({"request", "vary": [{"path", "values" | "range"}]}; docs/cluster.md)'
      security: [{bearer: []}, {}]
      requestBody:
        required: true
        content:
          application/json:
            schema: {type: object, required: [request, vary], properties: {request: {$ref: '#/components/schemas/TestRequest'}, vary: {type: array, items: {type: object}}}}
      responses:
        '201': {description: 'queued: id (the sweep, also the tests'' series_id), ids, estimate'}
        '400': {description: 'the body or a test of the product is invalid (reason depth or number for the JSON limits, as POST /api/tests)', content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}}
        '401': {$ref: '#/components/responses/Unauthorized'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '413': {description: more tests than --max-series, content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}}
        '415': {description: the body is not JSON, content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}}
        '422': {description: a test or the whole sweep is over the run-time limits, content: {application/json: {schema: {$ref: '#/components/schemas/Error'}}}}
        '503': {$ref: '#/components/responses/Unavailable'}
  /api/sweeps/{id}:
    parameters: [{$ref: '#/components/parameters/id'}]
    get:
      operationId: getSweep
      summary: a sweep's tests and a table of their values and summaries
      responses:
        '200': {description: 'id, axes, created_at, tests, table {columns, rows}'}
        '400': {$ref: '#/components/responses/BadRequest'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
  /api/presets:
    get:
      operationId: listPresets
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
        '403': {$ref: '#/components/responses/Forbidden'}
  /api/presets/{name}:
    get:
      operationId: getPreset
      summary: one preset's request
      parameters:
        - {name: name, in: path, required: true, schema: {type: string}}
      responses:
        '200': {description: 'the preset: name, description, request'}
        '403': {$ref: '#/components/responses/Forbidden'}
        '404': {$ref: '#/components/responses/NotFound'}
  /api/metrics:
    get:
      operationId: getMetrics
      summary: queue, worker, store and HTTP figures
      description: Prometheus text format (version 0.0.4) - vgl_queue_length, vgl_workers,
        vgl_workers_busy, vgl_tests{status}, vgl_store_writable, vgl_http_requests_total{code},
        vgl_http_request_duration_seconds (histogram), ... - unless the request accepts
        application/json, which gets the JSON view.
      responses:
        '200':
          description: figures
          content:
            text/plain:
              schema: {type: string}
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
                  store_writable: {type: boolean}
                  uptime_s: {type: number}
                  specimens:
                    type: object
                    nullable: true
                    description: the local workers' prepared specimens since start (null with
                      the Slurm executor, whose jobs count in their own processes); also
                      vgl_specimens_total{how} and vgl_specimen_waits_total
                    properties:
                      prepared: {type: integer, description: specimens prepared}
                      restored: {type: integer, description: specimens restored from the cache}
                      waits: {type: integer, description: "preparations a worker waited for, another preparing the same specimen or range"}
        '403': {$ref: '#/components/responses/Forbidden'}
