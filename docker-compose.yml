# Production-shaped stack: API, workers, PostgreSQL, Neo4j, Ollama.
#   docker compose up -d
#   docker compose exec ollama ollama pull gemma4:26b     # once; ~17 GB
#   docker compose exec api wmplan keys create --role operator
services:
  postgres:
    image: postgres:17
    environment:
      POSTGRES_USER: wmplan
      POSTGRES_PASSWORD: wmplan
      POSTGRES_DB: wmplan
    volumes: [pgdata:/var/lib/postgresql/data]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U wmplan -d wmplan"]
      interval: 5s
      retries: 20

  neo4j:
    image: neo4j:5
    environment:
      NEO4J_AUTH: neo4j/wmplan-graph
    volumes: [neo4jdata:/data]
    healthcheck:
      test: ["CMD-SHELL", "wget -qO- http://127.0.0.1:7474 >/dev/null || exit 1"]
      interval: 10s
      retries: 20

  ollama:
    image: ollama/ollama:latest
    volumes: [ollama:/root/.ollama]
    healthcheck:
      test: ["CMD", "ollama", "list"]
      interval: 15s
      retries: 20

  api:
    build: .
    command: ["wmplan", "serve", "--host", "0.0.0.0", "--port", "8000", "--no-worker"]
    ports: ["8000:8000"]
    volumes: [kernels:/var/lib/wmplan/kernels]  # step kernels: built once, shared
    environment: &wmplan-env
      WMPLAN_DATABASE_URL: postgresql://wmplan:wmplan@postgres:5432/wmplan
      WMPLAN_NEO4J_URI: bolt://neo4j:7687
      WMPLAN_NEO4J_USER: neo4j
      WMPLAN_NEO4J_PASSWORD: wmplan-graph
      WMPLAN_OLLAMA_HOST: http://ollama:11434
      WMPLAN_LLM_MODEL: gemma4:26b
      WMPLAN_LLM_DEADLINE_S: "30"  # above the model's load time on a cold Ollama
    depends_on:
      postgres: {condition: service_healthy}
      neo4j: {condition: service_healthy}
      ollama: {condition: service_started}

  worker:
    build: .
    command: ["wmplan", "worker", "--metrics-port", "9100"]
    volumes: [kernels:/var/lib/wmplan/kernels]
    environment:
      <<: *wmplan-env
      WMPLAN_COMPILE: "1"
      WMPLAN_WORKER_CONCURRENCY: "1"
      WMPLAN_HEARTBEAT_S: "10"
      WMPLAN_STALLED_AFTER_S: "30"
    deploy:
      replicas: 2
    depends_on:
      postgres: {condition: service_healthy}
    healthcheck:
      test: ["CMD", "python", "-c", "import psycopg, os; psycopg.connect(os.environ['WMPLAN_DATABASE_URL']).close()"]
      interval: 30s
      retries: 3

volumes:
  kernels:
  pgdata:
  neo4jdata:
  ollama:
