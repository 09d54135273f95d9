{{/* Chart name, truncated to the 63 characters of a DNS label. */}}
{{- define "isochron.name" -}}
{{- default .Chart.Name .Values.nameOverride | trunc 63 | trimSuffix "-" }}
{{- end }}

{{/* Full name: release-chart, or the release name when it already contains the chart's. */}}
{{- define "isochron.fullname" -}}
{{- if .Values.fullnameOverride }}
{{- .Values.fullnameOverride | trunc 63 | trimSuffix "-" }}
{{- else }}
{{- $name := default .Chart.Name .Values.nameOverride }}
{{- if contains $name .Release.Name }}
{{- .Release.Name | trunc 63 | trimSuffix "-" }}
{{- else }}
{{- printf "%s-%s" .Release.Name $name | trunc 63 | trimSuffix "-" }}
{{- end }}
{{- end }}
{{- end }}

{{- define "isochron.selectorLabels" -}}
app.kubernetes.io/name: {{ include "isochron.name" . }}
app.kubernetes.io/instance: {{ .Release.Name }}
{{- end }}

{{- define "isochron.labels" -}}
helm.sh/chart: {{ printf "%s-%s" .Chart.Name .Chart.Version | replace "+" "_" | trunc 63 | trimSuffix "-" }}
{{ include "isochron.selectorLabels" . }}
app.kubernetes.io/version: {{ .Chart.AppVersion | quote }}
app.kubernetes.io/managed-by: {{ .Release.Service }}
{{- end }}

{{/*
A value as the server parses it: integral numbers without an exponent (YAML numbers arrive
as float64, and 16777216 would otherwise render as 1.6777216e+07).
*/}}
{{- define "isochron.scalar" -}}
{{- if and (kindIs "float64" .) (eq (float64 (int64 .)) .) }}{{ int64 . }}
{{- else }}{{ toString . }}
{{- end }}
{{- end }}

{{/* ISOCHRON_* environment variables, one per non-null key of .Values.server. */}}
{{- define "isochron.serverEnv" -}}
{{- range $key, $value := .Values.server }}
{{- if not (kindIs "invalid" $value) }}
- name: ISOCHRON_{{ $key | snakecase | upper }}
  value: {{ include "isochron.scalar" $value | quote }}
{{- end }}
{{- end }}
{{- end }}

{{/*
Termination grace: the preStop sleep, the server's drain delay and grace, and a margin, in
whole seconds; a value set explicitly must cover the sum.
*/}}
{{- define "isochron.terminationGrace" -}}
{{- $drain := .Values.server.drainDelay | default 0 | float64 }}
{{- $grace := .Values.server.grace | default 10 | float64 }}
{{- $needed := addf .Values.preStopSleepSeconds $drain $grace | ceil | int64 }}
{{- $computed := add $needed (.Values.terminationMarginSeconds | int64) }}
{{- if kindIs "invalid" .Values.terminationGracePeriodSeconds }}
{{- $computed }}
{{- else }}
{{- $given := .Values.terminationGracePeriodSeconds | int64 }}
{{- if le $given $needed }}
{{- fail (printf "terminationGracePeriodSeconds=%d must exceed preStopSleepSeconds + server.drainDelay + server.grace = %d s" $given $needed) }}
{{- end }}
{{- $given }}
{{- end }}
{{- end }}
