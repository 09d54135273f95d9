{{- if .Values.service.headless.enabled }}
# Headless: DNS answers every ready pod's address, for gRPC client-side round_robin over
# dns:///<this name>.<namespace>.svc.cluster.local:<port>.
apiVersion: v1
kind: Service
metadata:
  name: {{ include "isochron.fullname" . }}-headless
  labels:
    {{- include "isochron.labels" . | nindent 4 }}
  {{- with .Values.service.headless.annotations }}
  annotations:
    {{- toYaml . | nindent 4 }}
  {{- end }}
spec:
  clusterIP: None
  publishNotReadyAddresses: false
  selector:
    {{- include "isochron.selectorLabels" . | nindent 4 }}
  ports:
    - name: grpc
      port: {{ .Values.service.port }}
      targetPort: grpc
      protocol: TCP
      appProtocol: kubernetes.io/h2c
{{- end }}
