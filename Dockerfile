# One image for the API, the worker and flower (docker-compose.yml picks the command).
FROM python:3.11-slim
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 \
    RIDESAFE_EXAMPLES_DIR=/srv/ridesafe/examples RIDESAFE_DATA_DIR=/var/lib/ridesafe
WORKDIR /srv/ridesafe
COPY pyproject.toml README.md ./
COPY solver ./solver
COPY app ./app
COPY worker ./worker
COPY examples ./examples
RUN pip install --no-cache-dir ".[flower]" \
    && useradd --system --create-home ridesafe \
    && mkdir -p /var/lib/ridesafe && chown ridesafe /var/lib/ridesafe
USER ridesafe
EXPOSE 8000
CMD ["uvicorn", "app.main:app", "--host", "0.0.0.0", "--port", "8000"]
