# RideSafe: Redis (broker, results, job records), the API and scalable workers.
#   docker compose up --build                      # api on http://localhost:8000
#   docker compose up --build --scale worker=4     # more workers, a threshold search ends sooner
#   docker compose --profile flower up             # also the Celery dashboard on :5555
x-ridesafe: &ridesafe
  build: .
  image: ridesafe:latest
  environment:
    RIDESAFE_REDIS_URL: redis://redis:6379/0
    RIDESAFE_ENVIRONMENT: ${RIDESAFE_ENVIRONMENT:-development}
    RIDESAFE_API_KEYS: ${RIDESAFE_API_KEYS:-}
    RIDESAFE_RESULT_EXPIRES_S: ${RIDESAFE_RESULT_EXPIRES_S:-604800}
  depends_on:
    redis:
      condition: service_healthy
  restart: unless-stopped

services:
  redis:
    image: redis:7-alpine
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10

  api:
    <<: *ridesafe
    command: ["uvicorn", "app.main:app", "--host", "0.0.0.0", "--port", "8000"]
    ports:
      - "8000:8000"
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz')"]
      interval: 10s
      timeout: 3s
      retries: 5

  worker:
    <<: *ridesafe
    command: ["celery", "-A", "worker.celery_app", "worker", "--loglevel=INFO", "--concurrency=1"]

  flower:
    <<: *ridesafe
    profiles: ["flower"]
    command: ["celery", "-A", "worker.celery_app", "flower", "--port=5555"]
    ports:
      - "5555:5555"

volumes:
  redis-data:
