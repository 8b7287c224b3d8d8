# The same set-up as on a bare Debian 12 machine: tools/bootstrap.sh does all of it.
#   docker build -f docker/Dockerfile -t hexabio . && docker run --rm hexabio
FROM python:3.11-slim-bookworm

RUN apt-get update \
    && apt-get install -y --no-install-recommends bash git \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /hexabio
COPY . .
RUN tools/bootstrap.sh

CMD ["tools/run-main"]
