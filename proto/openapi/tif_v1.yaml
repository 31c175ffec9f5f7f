openapi: 3.0.3
info:
  title: TIF trust service (REST)
  version: v1
  description: Generated from proto/tif/v1/trust_service.proto by proto/openapi/generate_openapi.py; do
    not edit.
servers:
- url: http://127.0.0.1:8080
components:
  schemas:
    Error:
      type: object
      description: A google.rpc.Status in the protobuf JSON mapping, its code by name.
      properties:
        code:
          type: string
          description: canonical code, e.g. INVALID_ARGUMENT
        message:
          type: string
        details:
          type: array
          items:
            type: object
            required:
            - '@type'
            description: google.rpc.BadRequest, ResourceInfo, RetryInfo or QuotaFailure
            properties:
              '@type':
                type: string
      required:
      - code
      - message
      - details
      additionalProperties: false
    tif.v1.AgentFrame:
      type: object
      properties:
        agent:
          type: string
        frame:
          $ref: '#/components/schemas/tif.v1.Frame'
      additionalProperties: false
    tif.v1.AgentMessage:
      type: object
      properties:
        sender:
          type: integer
        values:
          type: array
          items:
            oneOf:
            - type: number
            - type: string
              enum:
              - NaN
              - Infinity
              - -Infinity
      additionalProperties: false
    tif.v1.AgentVerdicts:
      type: object
      properties:
        agent:
          type: string
        step:
          oneOf:
          - type: string
            pattern: ^-?[0-9]+$
          - type: integer
        verdicts:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.MessageVerdict'
        absent:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.MessageVerdict'
        conditionScale:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
      additionalProperties: false
    tif.v1.BaselineFrame:
      type: object
      properties:
        episode:
          type: integer
        frame:
          $ref: '#/components/schemas/tif.v1.Frame'
        calibration:
          type: boolean
      additionalProperties: false
    tif.v1.DeleteDetectorRequest:
      type: object
      properties:
        name:
          type: string
        swarm:
          type: string
        agent:
          type: string
      additionalProperties: false
    tif.v1.DeleteDetectorResponse:
      type: object
      properties: {}
      additionalProperties: false
    tif.v1.Detector:
      type: object
      properties:
        name:
          type: string
        swarm:
          type: string
        agent:
          type: string
        spec:
          $ref: '#/components/schemas/tif.v1.DetectorSpec'
        baselineVectors:
          oneOf:
          - type: string
            pattern: ^-?[0-9]+$
          - type: integer
        calibrationVectors:
          oneOf:
          - type: string
            pattern: ^-?[0-9]+$
          - type: integer
        baselineEpisodes:
          type: integer
        featureDimension:
          type: integer
        threshold:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
        fitSeconds:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
        sendersPerFrame:
          type: integer
        generation:
          oneOf:
          - type: string
            pattern: ^-?[0-9]+$
          - type: integer
        calibrationEpisodes:
          type: integer
      additionalProperties: false
    tif.v1.DetectorSpec:
      type: object
      properties:
        kind:
          type: string
        featureConfiguration:
          type: string
        contamination:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
        nNeighbors:
          type: integer
        seed:
          oneOf:
          - type: string
            pattern: ^-?[0-9]+$
          - type: integer
        schema:
          $ref: '#/components/schemas/tif.v1.MessageSchema'
        sklearnExact:
          type: boolean
        calibrationFraction:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
        temporalReference:
          type: string
        recovery:
          type: string
        historyWindow:
          type: integer
        resyncAfter:
          type: integer
        falseAlarmBudget:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
        maxConditionScale:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
        placementShare:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
      additionalProperties: false
    tif.v1.FilterRequest:
      type: object
      properties:
        swarm:
          type: string
        agent:
          type: string
        frame:
          $ref: '#/components/schemas/tif.v1.Frame'
      additionalProperties: false
    tif.v1.FilterResponse:
      type: object
      properties:
        step:
          oneOf:
          - type: string
            pattern: ^-?[0-9]+$
          - type: integer
        verdicts:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.MessageVerdict'
        absent:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.MessageVerdict'
        conditionScale:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
      additionalProperties: false
    tif.v1.FitBatch:
      type: object
      properties:
        spec:
          $ref: '#/components/schemas/tif.v1.DetectorSpec'
        frames:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.BaselineFrame'
      additionalProperties: false
    tif.v1.Frame:
      type: object
      properties:
        step:
          oneOf:
          - type: string
            pattern: ^-?[0-9]+$
          - type: integer
        own:
          type: array
          items:
            oneOf:
            - type: number
            - type: string
              enum:
              - NaN
              - Infinity
              - -Infinity
        messages:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.AgentMessage'
      additionalProperties: false
    tif.v1.GetDetectorRequest:
      type: object
      properties:
        name:
          type: string
        swarm:
          type: string
        agent:
          type: string
      additionalProperties: false
    tif.v1.ListDetectorsRequest:
      type: object
      properties:
        parent:
          type: string
        swarm:
          type: string
        pageSize:
          type: integer
        pageToken:
          type: string
      additionalProperties: false
    tif.v1.ListDetectorsResponse:
      type: object
      properties:
        detectors:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.Detector'
        nextPageToken:
          type: string
      additionalProperties: false
    tif.v1.MessageSchema:
      type: object
      properties:
        messageSize:
          type: integer
        spatialDims:
          type: integer
        positionOffset:
          type: integer
        velocityOffset:
          type: integer
        dt:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
      additionalProperties: false
    tif.v1.MessageVerdict:
      type: object
      properties:
        sender:
          type: integer
        score:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
        trust:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
        trusted:
          type: boolean
        recovered:
          type: boolean
        values:
          type: array
          items:
            oneOf:
            - type: number
            - type: string
              enum:
              - NaN
              - Infinity
              - -Infinity
        withheld:
          type: boolean
        missing:
          type: boolean
      additionalProperties: false
    tif.v1.ResetAgentRequest:
      type: object
      properties:
        name:
          type: string
        swarm:
          type: string
        agent:
          type: string
      additionalProperties: false
    tif.v1.ResetAgentResponse:
      type: object
      properties: {}
      additionalProperties: false
    tif.v1.ScoreRequest:
      type: object
      properties:
        swarm:
          type: string
        agent:
          type: string
        frame:
          $ref: '#/components/schemas/tif.v1.Frame'
      additionalProperties: false
    tif.v1.ScoreResponse:
      type: object
      properties:
        step:
          oneOf:
          - type: string
            pattern: ^-?[0-9]+$
          - type: integer
        verdicts:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.MessageVerdict'
        absent:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.MessageVerdict'
        conditionScale:
          oneOf:
          - type: number
          - type: string
            enum:
            - NaN
            - Infinity
            - -Infinity
      additionalProperties: false
    tif.v1.StreamFilterRequest:
      type: object
      properties:
        swarm:
          type: string
        frames:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.AgentFrame'
        reset:
          type: boolean
        scoreOnly:
          type: boolean
      additionalProperties: false
    tif.v1.StreamFilterResponse:
      type: object
      properties:
        results:
          type: array
          items:
            $ref: '#/components/schemas/tif.v1.AgentVerdicts'
      additionalProperties: false
  securitySchemes:
    bearer:
      type: http
      scheme: bearer
security:
- bearer: []
paths:
  /healthz:
    get:
      operationId: Health
      summary: SERVING once every stored detector is restored
      responses:
        '200':
          description: SERVING
          content:
            application/json:
              schema:
                type: object
                properties:
                  status:
                    type: string
                    enum:
                    - SERVING
                required:
                - status
                additionalProperties: false
        default:
          description: '503 NOT_SERVING: starting, or shutting down'
  /v1/detectors:
    get:
      operationId: ListDetectorsBinding1
      summary: ListDetectors (gRPC tif.v1.TrustService/ListDetectors)
      parameters:
      - name: pageSize
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
      - name: pageToken
        in: query
        required: false
        schema:
          type: string
      - name: swarm
        in: query
        required: false
        schema:
          type: string
      - name: parent
        in: query
        required: false
        schema:
          type: string
      responses:
        '200':
          description: OK
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/tif.v1.ListDetectorsResponse'
        '400':
          description: invalid request (BadRequest names the field)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '401':
          description: no or unknown bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '403':
          description: the token does not grant this swarm
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        default:
          description: any other error (429 RESOURCE_EXHAUSTED with RetryInfo or QuotaFailure, 503, ...)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
  /v1/swarms/{swarm}/agents:
    get:
      operationId: ListDetectors
      summary: ListDetectors (gRPC tif.v1.TrustService/ListDetectors)
      parameters:
      - name: swarm
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      - name: pageSize
        in: query
        required: false
        schema:
          type: integer
          minimum: 0
      - name: pageToken
        in: query
        required: false
        schema:
          type: string
      responses:
        '200':
          description: OK
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/tif.v1.ListDetectorsResponse'
        '400':
          description: invalid request (BadRequest names the field)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '401':
          description: no or unknown bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '403':
          description: the token does not grant this swarm
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        default:
          description: any other error (429 RESOURCE_EXHAUSTED with RetryInfo or QuotaFailure, 503, ...)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
  /v1/swarms/{swarm}/agents/{agent}:
    get:
      operationId: GetDetector
      summary: GetDetector (gRPC tif.v1.TrustService/GetDetector)
      parameters:
      - name: swarm
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      - name: agent
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      responses:
        '200':
          description: OK
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/tif.v1.Detector'
        '400':
          description: invalid request (BadRequest names the field)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '401':
          description: no or unknown bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '403':
          description: the token does not grant this swarm
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '404':
          description: no detector was ever fitted for this agent (ResourceInfo names it)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        default:
          description: any other error (429 RESOURCE_EXHAUSTED with RetryInfo or QuotaFailure, 503, ...)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
    delete:
      operationId: DeleteDetector
      summary: DeleteDetector (gRPC tif.v1.TrustService/DeleteDetector)
      parameters:
      - name: swarm
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      - name: agent
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      responses:
        '200':
          description: OK
          content:
            application/json:
              schema:
                type: object
                additionalProperties: false
        '400':
          description: invalid request (BadRequest names the field)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '401':
          description: no or unknown bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '403':
          description: the token does not grant this swarm
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '404':
          description: no detector was ever fitted for this agent (ResourceInfo names it)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        default:
          description: any other error (429 RESOURCE_EXHAUSTED with RetryInfo or QuotaFailure, 503, ...)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
  /v1/swarms/{swarm}/agents/{agent}:filter:
    post:
      operationId: Filter
      summary: Filter (gRPC tif.v1.TrustService/Filter)
      parameters:
      - name: swarm
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      - name: agent
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      responses:
        '200':
          description: OK
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/tif.v1.FilterResponse'
        '400':
          description: invalid request (BadRequest names the field)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '401':
          description: no or unknown bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '403':
          description: the token does not grant this swarm
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '404':
          description: no detector was ever fitted for this agent (ResourceInfo names it)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        default:
          description: any other error (429 RESOURCE_EXHAUSTED with RetryInfo or QuotaFailure, 503, ...)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
      requestBody:
        required: false
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/tif.v1.FilterRequest'
  /v1/swarms/{swarm}/agents/{agent}:fit:
    post:
      operationId: FitBatch
      summary: 'Fit from one body (gRPC: the client-streaming Fit)'
      parameters:
      - name: swarm
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      - name: agent
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      responses:
        '200':
          description: OK
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/tif.v1.Detector'
        '400':
          description: invalid request (BadRequest names the field)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '401':
          description: no or unknown bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '403':
          description: the token does not grant this swarm
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        default:
          description: any other error (429 RESOURCE_EXHAUSTED with RetryInfo or QuotaFailure, 503, ...)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
      requestBody:
        required: false
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/tif.v1.FitBatch'
  /v1/swarms/{swarm}/agents/{agent}:reset:
    post:
      operationId: ResetAgent
      summary: ResetAgent (gRPC tif.v1.TrustService/ResetAgent)
      parameters:
      - name: swarm
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      - name: agent
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      responses:
        '200':
          description: OK
          content:
            application/json:
              schema:
                type: object
                additionalProperties: false
        '400':
          description: invalid request (BadRequest names the field)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '401':
          description: no or unknown bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '403':
          description: the token does not grant this swarm
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '404':
          description: no detector was ever fitted for this agent (ResourceInfo names it)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        default:
          description: any other error (429 RESOURCE_EXHAUSTED with RetryInfo or QuotaFailure, 503, ...)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
      requestBody:
        required: false
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/tif.v1.ResetAgentRequest'
  /v1/swarms/{swarm}/agents/{agent}:score:
    post:
      operationId: Score
      summary: Score (gRPC tif.v1.TrustService/Score)
      parameters:
      - name: swarm
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      - name: agent
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      responses:
        '200':
          description: OK
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/tif.v1.ScoreResponse'
        '400':
          description: invalid request (BadRequest names the field)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '401':
          description: no or unknown bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '403':
          description: the token does not grant this swarm
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '404':
          description: no detector was ever fitted for this agent (ResourceInfo names it)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        default:
          description: any other error (429 RESOURCE_EXHAUSTED with RetryInfo or QuotaFailure, 503, ...)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
      requestBody:
        required: false
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/tif.v1.ScoreRequest'
  /v1/swarms/{swarm}:streamStep:
    post:
      operationId: StreamFilter
      summary: StreamFilter (gRPC tif.v1.TrustService/StreamFilter)
      parameters:
      - name: swarm
        in: path
        required: true
        schema:
          type: string
          pattern: ^[A-Za-z0-9_.-]{1,128}$
      responses:
        '200':
          description: OK
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/tif.v1.StreamFilterResponse'
        '400':
          description: invalid request (BadRequest names the field)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '401':
          description: no or unknown bearer token
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '403':
          description: the token does not grant this swarm
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        '404':
          description: no detector was ever fitted for this agent (ResourceInfo names it)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
        default:
          description: any other error (429 RESOURCE_EXHAUSTED with RetryInfo or QuotaFailure, 503, ...)
          content:
            application/json:
              schema:
                $ref: '#/components/schemas/Error'
      requestBody:
        required: false
        content:
          application/json:
            schema:
              $ref: '#/components/schemas/tif.v1.StreamFilterRequest'
